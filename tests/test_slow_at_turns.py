"""SlowAtTurns and its speed profile: v ≤ √(a/κ) at a turn, braking at a, one capped row."""

import math

import numpy as np
import pytest

from vf_drake import FixtureError
from vf_drake.curves import CurveLine, PathCurve, polyline_samples
from vf_drake.fixtures import SlowAtTurns
from vf_drake.fixtures.slow_at_turns import STRAIGHT_SPEED, TurnSpeedProfile
from vf_drake.kinematics import FrameKinematics, TaskFrame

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


def test_a_circle_has_one_over_its_radius_as_curvature():
    curve = PathCurve(circle(0.01))
    u = np.linspace(curve.start, curve.end, 50)[5:-5]  # the interpolant's ends wander
    np.testing.assert_allclose(curve.curvatures(u), 100.0, rtol=1e-3)


def test_on_a_circle_the_limit_is_the_centripetal_speed():
    curve = PathCurve(circle(0.01))
    u, v = TurnSpeedProfile(curve, A)
    middle = (u > 0.2 * curve.end) & (u < 0.8 * curve.end)
    np.testing.assert_allclose(v[middle], math.sqrt(A * 0.01), rtol=2e-3)


def test_the_profile_turns_and_brakes_with_at_most_a(corners):
    u, v = TurnSpeedProfile(corners, A)
    assert np.all(v <= np.sqrt(A / corners.curvatures(u)) * (1 + 1e-12))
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
    expected = (c.tangent @ J_v) / (fixture.speed_limit(c.parameter) * h)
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
    for bad in (0.0, -1.0, math.inf, math.nan, True, "1"):
        with pytest.raises(FixtureError, match=r"fixture 'slow': acceleration must be"):
            SlowAtTurns("slow", frame, line, acceleration=bad)
    with pytest.raises(FixtureError, match=r"fixture 'slow': line must be a CurveLine"):
        SlowAtTurns("slow", frame, ([0, 0, 0], [1, 0, 0]), acceleration=A)


def test_the_profile_is_the_lower_envelope_of_the_braking_cones(corners):
    u, v = TurnSpeedProfile(corners, A)
    s = corners.arc_length(u)
    turn = np.minimum(A / corners.curvatures(u), STRAIGHT_SPEED**2)
    picked = slice(None, None, 37)
    brute = np.min(turn[None, :] + 2 * A * np.abs(s[picked, None] - s[None, :]), axis=1)
    np.testing.assert_allclose(v[picked] ** 2, brute, rtol=1e-9, atol=1e-15)
