"""OnlyCloser: contract tests on the mixed arm — a measure's error may shrink, never grow."""

import math

import numpy as np
import pytest

from vf_drake import (
    FixtureError,
    FollowInput,
    Goal,
    Line,
    MaintainDirection,
    MoveAlongLine,
    Phase,
    RotateAroundLine,
    Status,
    StayOnPoint,
    VirtualFixtureProblem,
)
from vf_drake.fixtures.only_closer import OnlyCloser
from vf_drake.geometry import perpendicular_basis

from mixed_arm import Q0

H = 1e-3


def _point_measure(tip, k):
    """VF1 at a point 20 mm from the tip (a large error, as at the start of a substep)."""
    return StayOnPoint("to_point", tip, k.p_WF + 0.02 * np.array([0.6, 0.0, 0.8]))


def _direction_measure(tip, k):
    """VF2 toward a direction 40° from the tip's axis."""
    B = perpendicular_basis(k.axis_W)
    target = math.cos(0.7) * k.axis_W + math.sin(0.7) * B[:, 0]
    return MaintainDirection("to_direction", tip, target)


def _line_measure(tip, k):
    """VF3 to a line 5 mm away."""
    B = perpendicular_basis(k.axis_W)
    return MoveAlongLine("to_line", tip, Line(k.p_WF + 0.005 * B[:, 0], B[:, 1]))


def _cone_measure(tip, k):
    """VF4 at an angle 30° larger than the tip's."""
    B = perpendicular_basis(k.axis_W)
    return RotateAroundLine("to_cone", tip, B[:, 0], angle=math.pi / 2 + 0.5)


MEASURES = [_point_measure, _direction_measure, _line_measure, _cone_measure]
IDS = ["vf1", "vf2", "vf3", "vf4"]


def _random_inputs(seed, count=60):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield np.r_[rng.normal(size=3) * 0.5, rng.normal(size=3) * 0.01]


def _error(fixture, problem, q):
    """|error| (VF4's is signed)."""
    return abs(fixture.error(problem.FrameKinematics(q, "tip")))


@pytest.mark.parametrize("build", MEASURES, ids=IDS)
def test_the_error_is_the_measure_error(tip, tip_kinematics, build):
    measure = build(tip, tip_kinematics)
    closer = OnlyCloser(measure)
    assert closer.error(tip_kinematics) == pytest.approx(measure.error(tip_kinematics))
    assert closer.name == measure.name and closer.frame == measure.frame
    assert closer.acts_on == measure.acts_on
    assert closer.violation(closer.error(tip_kinematics)) == 0.0
    rows = closer.compute_rows(tip_kinematics, np.zeros(6), H)
    assert rows.bound_matrix.shape == (1, 7) and rows.bound_offset.shape == (1,)


@pytest.mark.parametrize("build", MEASURES, ids=IDS)
def test_no_input_ever_lengthens_the_error(arm, tip, tip_kinematics, build):
    closer = OnlyCloser(build(tip, tip_kinematics))
    problem = VirtualFixtureProblem(arm, [closer])
    q = Q0.copy()
    previous = _error(closer, problem, q)
    start, grown = previous, 0.0
    part = slice(3, 6) if closer.acts_on == "translation" else slice(0, 3)
    for V in _random_inputs(1):
        result = problem.Solve(q, V, H)
        assert result.report.status == Status.OK, result.report.message
        step = problem.FrameKinematics(q, "tip").J_WF[part] @ result.report.dq
        q = q + result.report.dq
        now = _error(closer, problem, q)
        # Never longer to first order (that would be ~‖step‖); at second order, across the
        # error, about ‖step‖² / (2‖d‖).
        assert now - previous <= step @ step / previous + 1e-12, (now - previous, step)
        grown += max(now - previous, 0.0)
        previous = now
    assert grown < 1e-4 * start


@pytest.mark.parametrize("build", MEASURES, ids=IDS)
def test_input_toward_the_target_is_followed(arm, tip, tip_kinematics, build):
    measure = build(tip, tip_kinematics)
    closer = OnlyCloser(measure)
    problem = VirtualFixtureProblem(arm, [closer])
    # The input that shortens the bounded error at 5 mm/s or 0.5 rad/s: against ĝ.
    rows = measure.compute_rows(tip_kinematics, np.zeros(6), H)
    J = tip_kinematics.J_WF
    g = rows.bound_offset / np.linalg.norm(rows.bound_offset)
    direction = np.linalg.lstsq(J.T, -(g @ rows.bound_matrix), rcond=None)[0]
    part = slice(3, 6) if measure.acts_on == "translation" else slice(0, 3)
    V = np.zeros(6)
    V[part] = direction[part] / np.linalg.norm(direction[part])
    V[part] *= 0.005 if measure.acts_on == "translation" else 0.5
    before = _error(closer, problem, Q0)
    result = problem.Solve(Q0, V, H)
    assert result.report.status == Status.OK
    moved = J[part] @ result.report.dq
    np.testing.assert_allclose(moved, V[part] * H, rtol=0.02, atol=1e-9)
    assert _error(closer, problem, Q0 + result.report.dq) < before
    # Exactly away: stopped.
    result = problem.Solve(Q0, -V, H)
    assert result.report.status == Status.OK
    assert np.linalg.norm(J[part] @ result.report.dq) < 0.05 * np.linalg.norm(V[part] * H)
    assert _error(closer, problem, Q0 + result.report.dq) <= before + 1e-10


def test_motion_across_the_error_is_free(arm, tip, tip_kinematics):
    measure = _point_measure(tip, tip_kinematics)
    problem = VirtualFixtureProblem(arm, [OnlyCloser(measure)])
    delta = tip_kinematics.p_WF - measure.point_W
    across = np.cross(delta, [0.0, 1.0, 0.0])
    V = np.r_[0, 0, 0, 0.004 * across / np.linalg.norm(across)]
    result = problem.Solve(Q0, V, H)
    assert result.report.status == Status.OK
    np.testing.assert_allclose(
        tip_kinematics.J_WF[3:] @ result.report.dq, V[3:] * H, rtol=0.02, atol=1e-9
    )


def test_it_works_beside_guides_and_holds_nothing_at_the_target(arm, tip, tip_kinematics):
    """At the target (error ≈ 0) the bound is a half-space through Δq = 0: still feasible."""
    k = tip_kinematics
    closer = OnlyCloser(StayOnPoint("at", tip, k.p_WF, tolerance=0.0))
    problem = VirtualFixtureProblem(arm, [closer, FollowInput("turn", tip, components="rotation")])
    for V in _random_inputs(2, count=10):
        result = problem.Solve(Q0, V, H)
        assert result.report.status == Status.OK, result.report.message


def test_the_measure_needs_a_bound(tip):
    with pytest.raises(FixtureError) as info:
        OnlyCloser(FollowInput("free", tip))
    assert str(info.value) == "fixture 'free': the measure must be a fixture with a bound"
    with pytest.raises(FixtureError) as info:
        OnlyCloser("tip", name="x")
    assert str(info.value) == "fixture 'x': the measure must be a fixture with a bound"


def test_goal_errors_are_the_measures_errors_in_or_out_of_the_program(arm, tip, tip_kinematics):
    """A goal on one of its phase's fixtures reads that fixture's rows; any other goal measures
    itself. Both report the measure's error at the measured q."""
    k = tip_kinematics
    in_program = OnlyCloser(_point_measure(tip, k))
    outside = _direction_measure(tip, k)
    phase = Phase(
        "align",
        [in_program, FollowInput("turn", tip, components="rotation")],
        [Goal(in_program, 1e-4), Goal(outside, 0.01)],
    )
    problem = VirtualFixtureProblem(arm, phases=[phase])
    q = Q0 + 0.01
    result = problem.Solve(q, np.r_[0.1, 0, 0, 0, 0.004, 0], H)
    assert result.report.status == Status.OK, result.report.message
    at_q = problem.FrameKinematics(q, "tip")
    np.testing.assert_allclose(
        result.goal_errors, [in_program.error(at_q), outside.error(at_q)], rtol=1e-12
    )
    # Measured at q, not at the Q0 the fixtures were made at.
    assert abs(result.goal_errors[0] - in_program.error(k)) > 1e-4


def test_only_closer_is_exported_as_the_other_fixtures_are():
    import vf_drake
    import vf_drake.fixtures

    assert vf_drake.OnlyCloser is vf_drake.fixtures.OnlyCloser is OnlyCloser
    assert "OnlyCloser" in vf_drake.__all__ and "OnlyCloser" in vf_drake.fixtures.__all__
