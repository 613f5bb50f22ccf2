"""SlowAtTurns and its speed profile: v ≤ √(a/κ) at a turn, braking at a, one capped row."""

import math

import numpy as np
import pytest

from vf_drake import FixtureError
from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.curves import CurveLine, PathCurve, polyline_samples
from vf_drake.diagram import ControlJointLimits
from vf_drake.fixtures import SlowAtTurns
from vf_drake.fixtures.slow_at_turns import STRAIGHT_SPEED, TurnSpeedProfile
from vf_drake.kinematics import FrameKinematics, TaskFrame
from vf_drake.problem import VirtualFixtureProblem
from vf_drake.scenario import LoadScenario

from scenario_tasks import build_task

A = 1.0  # m/s²


def circle(radius=0.01, turn=math.pi, count=60):
    """Samples on an arc of ``radius`` (m) through ``turn`` (rad), shape (count, 3)."""
    theta = np.linspace(0.0, turn, count)
    return np.c_[radius * np.cos(theta), radius * np.sin(theta), np.zeros(count)]


@pytest.fixture(scope="module")
def corners():
    """The path-following task's path: 90° and 135° turns of 0.1–0.5 mm radius."""
    vertices = [[0, 0], [0.016, 0], [0.016, 0.012], [0.004, 0.012], [0.013, 0.021], [0, 0.021]]
    samples, _ = polyline_samples(vertices, 0.002)
    return PathCurve(samples)


def test_a_circle_turns_at_one_over_its_radius():
    curve = PathCurve(circle(0.01))
    u = np.linspace(curve.start, curve.end, 500)[50:-50]  # the interpolant's ends wander
    np.testing.assert_allclose(curve.turning_rates(u), 100.0, rtol=1e-3)


def test_a_degree_one_paths_corner_turns_within_a_step():
    # c'' is zero either side of a polyline's corner: the tangent jumps there by 90°.
    samples, _ = polyline_samples([[0, 0], [0.01, 0], [0.01, 0.01]], 0.002)
    curve = PathCurve(samples, degree=1)
    u = np.linspace(curve.start, curve.end, 2001)
    rates = curve.turning_rates(u)
    step = np.diff(curve.arc_length(u))
    np.testing.assert_allclose(np.sum(rates * step), math.pi / 2, rtol=1e-9)
    _, v = TurnSpeedProfile(curve, A)
    assert v.min() < 0.005  # m/s: slow at the corner, not the straight speed


def test_on_a_circle_the_limit_is_the_centripetal_speed():
    curve = PathCurve(circle(0.01))
    u, v = TurnSpeedProfile(curve, A)
    middle = (u > 0.2 * curve.end) & (u < 0.8 * curve.end)
    np.testing.assert_allclose(v[middle], math.sqrt(A * 0.01), rtol=2e-3)


def test_the_profile_turns_and_brakes_with_at_most_a(corners):
    u, v = TurnSpeedProfile(corners, A)
    rates = corners.turning_rates(u)
    kappa = np.maximum(np.r_[rates[0], rates], np.r_[rates, rates[-1]])
    assert np.all(v <= np.sqrt(A / kappa) * (1 + 1e-12))
    assert np.all(v <= STRAIGHT_SPEED)
    # Braking into a turn, either way along the path: |d(v²)/ds| ≤ 2a.
    ds = np.diff(corners.arc_length(u))
    assert np.all(np.abs(np.diff(v**2)) <= 2 * A * ds * (1 + 1e-9))
    # C₁'s sharpest turns (0.1 mm radius) allow √(a r) = 10 mm/s; its straights much more.
    assert 0.0095 < v.min() < 0.0105
    assert v.max() > 0.1


def _kinematics(J_v):
    J = np.vstack((np.zeros((3, J_v.shape[1])), J_v))
    return FrameKinematics(
        p_WF=np.zeros(3), R_WF=np.eye(3), axis_W=np.array([0.0, 0.0, 1.0]), J_WF=J
    )


def test_its_row_is_the_tangent_step_over_the_speed_limit_times_h(corners):
    line = CurveLine(corners)
    fixture = SlowAtTurns("slow", TaskFrame("tip", "tool"), line, acceleration=A)
    p = corners.point(0.03) + [1e-5, 0, 0]
    c = line.closest(p)
    J_v = np.arange(21.0).reshape(3, 7) / 10
    h = 1e-3
    rows = fixture.compute_rows(_kinematics(J_v), np.zeros(6), h)
    expected = (c.tangent @ J_v) / (fixture.step_cap(c.parameter, h) * h)
    np.testing.assert_allclose(rows.bound_matrix, expected[None, :])
    np.testing.assert_array_equal(rows.bound_offset, [0.0])
    assert rows.objective_matrix.shape == (0, 7) and rows.error == 0.0
    assert fixture.tolerance == 1.0  # |t̂ᵀJ_v Δq| ≤ v_max h
    u, v = TurnSpeedProfile(corners, A)
    assert fixture.speed_limit(u[1234]) == pytest.approx(v[1234])
    assert fixture.speed_limit(-1.0) == pytest.approx(v[0])  # clamped to the curve


def test_bad_arguments_are_named(corners):
    frame = TaskFrame("tip", "tool")
    line = CurveLine(corners)
    for bad in (0.0, -1.0, 1e-4, math.inf, math.nan, True, "1"):
        with pytest.raises(FixtureError, match=r"fixture 'slow': acceleration must be"):
            SlowAtTurns("slow", frame, line, acceleration=bad)
    with pytest.raises(FixtureError, match=r"fixture 'slow': line must be a CurveLine"):
        SlowAtTurns("slow", frame, ([0, 0, 0], [1, 0, 0]), acceleration=A)


def test_the_profile_is_the_lower_envelope_of_the_braking_cones(corners):
    u, v = TurnSpeedProfile(corners, A)
    s = corners.arc_length(u)
    rates = corners.turning_rates(u)
    kappa = np.maximum(np.r_[rates[0], rates], np.r_[rates, rates[-1]])
    turn = np.minimum(A / kappa, STRAIGHT_SPEED**2)
    picked = slice(None, None, 37)
    brute = np.min(turn[None, :] + 2 * A * np.abs(s[picked, None] - s[None, :]), axis=1)
    np.testing.assert_allclose(v[picked] ** 2, brute, rtol=1e-9, atol=1e-15)


def test_a_long_steps_cap_is_the_least_within_its_reach(corners):
    # 3 mm before the sharpest turn at 150 ms: a step at the speed allowed here would reach past
    # the turn, so the cap is the turn's.
    fixture = SlowAtTurns("slow", TaskFrame("tip", "tool"), CurveLine(corners), acceleration=A)
    u, v = TurnSpeedProfile(corners, A)
    turn = int(np.argmin(v))
    before = u[turn] - 0.003
    assert fixture.speed_limit(before) * 0.15 > 0.003  # the step would reach the turn
    assert fixture.step_cap(before, 0.15) == pytest.approx(v[turn])
    # at 1 kHz the reach is 0.08 mm: the profile brakes by 1 % over it
    assert 0.98 < fixture.step_cap(before, 1e-3) / fixture.speed_limit(before) <= 1.0


def test_the_users_relax_widens_tolerances_not_the_speed_cap():
    scenario = LoadScenario(DIAGRAMS_DIR / "path_following.yaml")
    task, model = build_task(scenario)
    tip_on_c1 = task.phases()[0].fixtures[0]
    # At the path's start, braking at 1e-3 m/s² into the first turn 16 mm on: about 6 mm/s.
    slow = SlowAtTurns("slow", task.tip, task.tip_line, acceleration=1e-3)
    limits = ControlJointLimits(scenario, model.plant)
    problem = VirtualFixtureProblem(model.plant, [tip_on_c1, slow], joint_limits=limits)
    h = 1e-3
    V = np.r_[0, 0, 0, 0.02, 0, 0]  # 20 mm/s along the first segment (+x)
    for relax in (False, True):
        result = problem.Solve(model.q0, V, h, relax=relax)
        assert result.report.moves, result.report.message
        J_v = result.kinematics["tool_tip"].J_WF[3:]
        along = float(slow.line.last.tangent @ J_v @ result.report.dq)
        cap = slow.step_cap(slow.line.last.parameter, h) * h
        assert cap < 0.01 * h and along == pytest.approx(cap, rel=1e-6)


def test_within_a_step_of_the_end_the_row_stops_the_frame_there(corners):
    line = CurveLine(corners)
    fixture = SlowAtTurns("slow", TaskFrame("tip", "tool"), line, acceleration=A)
    J_v = np.eye(3, 7)
    h = 0.15  # a long period: the cap's step reaches past the end
    for left in (1e-3, 0.0):
        u = corners.parameter_at(corners.length - left)
        c = line.closest(corners.point(u))
        rows = fixture.compute_rows(_kinematics(J_v), np.zeros(6), h)
        cap = fixture.step_cap(c.parameter, h) * h  # m: the step the row allows either way
        lo, hi = fixture.interval()
        assert lo == -1.0
        assert hi * cap == pytest.approx(left, abs=1e-9)  # forward: no farther than the end
        np.testing.assert_allclose(rows.bound_matrix * cap, (c.tangent @ J_v)[None, :])
    # Elsewhere, the cap either way.
    line.closest(corners.point(0.03))
    fixture.compute_rows(_kinematics(J_v), np.zeros(6), 1e-3)
    assert fixture.interval() == (-1.0, 1.0)
