"""The hold-or-command decision of §22.2.2: every unsafe tick holds and says why."""

import math
import re

import numpy as np
import pytest
from pydrake.solvers import SolutionResult

from vf_drake import (
    FixtureError,
    FollowInput,
    JointLimits,
    ModelError,
    MoveAlongLine,
    SafetyLimits,
    Status,
    StayOnPoint,
    TaskFrame,
    VirtualFixtureProblem,
)

from mixed_arm import Q0, mixed_arm_sdf
from tip_fixtures import line_along_x

H = 1e-3


def _assert_holds(result, status, fixtures=None):
    assert result.report.status == status, result.report.message
    np.testing.assert_array_equal(result.report.dq, 0.0)
    assert result.report.message
    if fixtures is not None:
        assert result.report.fixtures == fixtures


def test_invalid_input_holds(arm, tip, tip_kinematics):
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    _assert_holds(
        problem.Solve(Q0, np.r_[0, 0, 0, 0.01, 0, 0], H, input_valid=False), Status.INPUT_INVALID
    )


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_user_input_holds(arm, tip, tip_kinematics, bad):
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    _assert_holds(problem.Solve(Q0, np.r_[0, 0, 0, bad, 0, 0], H), Status.NON_FINITE)


def test_non_finite_robot_state_holds(arm, tip, tip_kinematics):
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    q = Q0.copy()
    q[3] = np.nan
    _assert_holds(problem.Solve(q, np.zeros(6), H), Status.NON_FINITE)


@pytest.mark.parametrize("reading", [0.3 + 0.041, -0.1 - 0.041, 10.0, 1e300])
def test_a_joint_read_far_beyond_its_range_holds_as_an_encoder_fault(
    arm, tip, tip_kinematics, reading
):
    # j2 is a 0.4 m stage, [-0.1, 0.3] m: more than 10 % of its range out is no overshoot.
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    q = Q0.copy()
    q[1] = reading
    _assert_holds(problem.Solve(q, np.r_[0, 0, 0, 0.01, 0, 0], H), Status.STATE_OUT_OF_RANGE)
    assert "joint 'j2' reads" in problem.Solve(q, np.zeros(6), H).report.message


@pytest.mark.parametrize("reading", [0.3 + 0.039, -0.1 - 0.039])
def test_a_joint_a_little_beyond_its_range_may_come_back(arm, tip, tip_kinematics, reading):
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    q = Q0.copy()
    q[1] = reading
    report = problem.Solve(q, np.r_[0, 0, 0, 0.01, 0, 0], H).report
    assert report.status == Status.OK, report.message
    assert report.dq[1] * (reading - 0.1) <= 0.0  # toward the range, or not at all


def test_the_overrun_margin_is_a_safety_limit(arm, tip, tip_kinematics):
    wide = SafetyLimits(max_limit_overrun=100.0)
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)], safety=wide)
    q = Q0.copy()
    q[1] = 10.0
    assert problem.Solve(q, np.zeros(6), H).report.status == Status.OK
    with pytest.raises(FixtureError, match="max_limit_overrun must be a finite number > 0"):
        SafetyLimits(max_limit_overrun=0.0)


def test_huge_user_input_holds(arm, tip, tip_kinematics):
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    result = problem.Solve(Q0, np.r_[0, 0, 0, 1e30, 0, 0], H)
    _assert_holds(result, Status.INPUT_OUT_OF_RANGE)
    assert "limits are 0.1 m/s" in result.report.message


def test_non_finite_fixture_target_holds_and_names_the_fixture(arm, tip):
    class BrokenCurve:
        def line_at(self, p_WF):
            return np.full(3, np.nan), np.array([1.0, 0.0, 0.0])

    problem = VirtualFixtureProblem(arm, [MoveAlongLine("curve", tip, BrokenCurve())])
    _assert_holds(problem.Solve(Q0, np.zeros(6), H), Status.NON_FINITE, ("curve",))


def test_frame_that_cannot_translate_is_near_singular(arm, tip_kinematics):
    # On the first joint's axis: j1 turns it, no joint moves its origin.
    axis_point = TaskFrame("axis_point", "link1")
    problem = VirtualFixtureProblem(arm, [StayOnPoint("stuck", axis_point, [0, 0, 0.1])])
    result = problem.Solve(Q0, np.zeros(6), H)
    _assert_holds(result, Status.NEAR_SINGULAR, ("stuck",))
    assert "lost rank" in result.report.message


def test_a_task_frame_fixed_to_the_world_is_refused(arm, tip):
    """It had built, then held every tick as near-singular."""
    base = TaskFrame("base_point", "link0")
    message = r"^task frame 'base_point' \(on 'link0'\) is not moved by any joint of the plant"
    with pytest.raises(FixtureError, match=message):
        VirtualFixtureProblem(arm, [StayOnPoint("stuck", base, [0, 0, 0])])
    with pytest.raises(FixtureError, match=message):
        VirtualFixtureProblem(arm, [FollowInput("hand", tip)], command_frame=base)


def test_singular_check_can_be_disabled(arm):
    axis_point = TaskFrame("axis_point", "link1")
    problem = VirtualFixtureProblem(
        arm,
        [StayOnPoint("stuck", axis_point, [0, 0, 0.1])],
        safety=SafetyLimits(min_singular_value=0),
    )
    assert problem.Solve(Q0, np.zeros(6), H).report.status == Status.OK


def test_strict_bound_forcing_unasked_motion_is_a_residual_hold(arm, tip, tip_kinematics):
    # The objective asks to stay put (correction speed 0); the strict bound forces a jump.
    k = tip_kinematics
    point = StayOnPoint(
        "pinned", tip, k.p_WF + [1.3e-4, 0, 0], recovery="strict", correction_speed=0.0
    )
    problem = VirtualFixtureProblem(arm, [point, FollowInput("hand", tip)])
    _assert_holds(problem.Solve(Q0, np.zeros(6), H), Status.RESIDUAL_TOO_LARGE)


def test_relax_is_explicit_and_widens_tolerances(arm, tip, tip_kinematics):
    line = line_along_x(tip, tip_kinematics, tolerance=1e-4, correction_speed=0.0)
    push = FollowInput("push", tip, components="translation")
    problem = VirtualFixtureProblem(arm, [line, push])

    def drift(relax):
        q = Q0.copy()
        for _ in range(300):
            result = problem.Solve(q, np.r_[0, 0, 0, 0, 0.005, 0], H, relax=relax)
            q = q + result.report.dq
        return result, line.error(problem.FrameKinematics(q, "tip"))

    held, error = drift(relax=False)
    assert held.report.status == Status.OK and error <= 1e-4 + 1e-7
    relaxed, error = drift(relax=True)
    assert relaxed.report.status == Status.RELAXED
    assert 1e-4 < error <= 1e-3 + 1e-7  # relax_scale 10 × ε, never more


def test_loose_solver_tolerances_are_caught_as_bound_violations(arm, tip, tip_kinematics):
    line = line_along_x(tip, tip_kinematics, representation="polyhedral", tolerance=1e-5)
    problem = VirtualFixtureProblem(
        arm,
        [line, FollowInput("push", tip)],
        solver="osqp",
        solver_options={"eps_abs": 1e-1, "eps_rel": 1e-1, "polishing": 0},
    )
    statuses = set()
    q = Q0.copy()
    for i in range(50):
        V = np.r_[0, 0, 0, 0.0, 0.02 * math.cos(i), 0.02]
        result = problem.Solve(q, V, H)
        statuses.add(result.report.status)
        q = q + result.report.dq
        assert line.error(problem.FrameKinematics(q, "tip")) <= 1e-5 * 1.09 + 2e-6
    assert Status.BOUND_VIOLATED in statuses


def test_solver_failure_holds(arm, tip, tip_kinematics):
    line = line_along_x(tip, tip_kinematics, representation="polyhedral")
    problem = VirtualFixtureProblem(
        arm,
        [line, FollowInput("push", tip)],
        solver="osqp",
        solver_options={"max_iter": 1, "polishing": 0},
        unconstrained_first=False,
    )
    result = problem.Solve(Q0, np.r_[0, 0, 0, 0.01, 0.01, 0], H)
    _assert_holds(result, Status.SOLVER_FAILED)
    assert SolutionResult.kIterationLimit.name in result.report.message


def test_phase_out_of_range_holds(arm, tip, tip_kinematics):
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    _assert_holds(problem.Solve(Q0, np.zeros(6), H, phase=3), Status.INPUT_INVALID)


@pytest.mark.parametrize(
    "q, V, period, message",
    [
        (Q0[:-1], np.zeros(6), H, r"q must have shape \(7,\); got \(6,\)"),
        (Q0[:, None], np.zeros(6), H, r"q must have shape \(7,\); got \(7, 1\)"),
        ("abc", np.zeros(6), H, r"q must be 7 real numbers \(rad or m\); got 'abc'"),
        # A complex q or V had been cast, its imaginary part dropped with only a warning.
        (
            Q0 + 1j,
            np.zeros(6),
            H,
            r"q must be 7 real numbers \(rad or m\); got array\(\[ 0.3 \+1.j",
        ),
        (
            Q0,
            np.zeros(6) + 0j,
            H,
            r"V_user must be 6 real numbers, \[ω; v\]; got array\(\[0.\+0.j",
        ),
        (
            [0.1, [1, 2]] + [0.0] * 5,
            np.zeros(6),
            H,
            r"q must be 7 real numbers \(rad or m\); got \[0.1",
        ),
        (Q0, np.zeros(5), H, r"V_user must be \[ω; v\], shape \(6,\); got \(5,\)"),
        (Q0, None, H, r"V_user must be \[ω; v\], shape \(6,\); got \(\)"),
        # Checked before the reading: a caller's error is not hidden by a NaN q's hold.
        (Q0 * math.nan, np.zeros(3), H, r"V_user must be \[ω; v\], shape \(6,\); got \(3,\)"),
        (Q0, "abc", H, "V_user must be 6 real numbers, \\[ω; v\\]; got 'abc'"),
        (Q0, np.zeros(6), 0.0, "the period must be finite and > 0 s; got 0.0"),
        (Q0, np.zeros(6), math.nan, "the period must be finite and > 0 s; got nan"),
        (Q0, np.zeros(6), None, "the period must be finite and > 0 s; got None"),
        (Q0, np.zeros(6), "1e-3", "the period must be finite and > 0 s; got '1e-3'"),
        (Q0, np.zeros(6), True, "the period must be finite and > 0 s; got True"),  # not 1 s
        (Q0, np.zeros(6), 1e-300, r"the period must be from 1e-05 to 1 s; got 1e-300"),
        (Q0, np.zeros(6), 100.0, r"the period must be from 1e-05 to 1 s; got 100"),
    ],
)
def test_malformed_arguments_are_a_clear_error_not_a_crash(
    arm, tip, tip_kinematics, q, V, period, message
):
    # A q of the wrong size would abort the interpreter in Drake's SetPositions.
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    with pytest.raises(FixtureError, match=message):
        problem.Solve(q, V, period)


@pytest.mark.parametrize("flag", ["relax", "input_valid"])
@pytest.mark.parametrize("value", [0.3, "False", None, np.array([True])])
def test_the_flags_must_be_bools(arm, tip, tip_kinematics, flag, value):
    # A truthy 0.3 or "False" had relaxed the tolerances ten-fold, or let the robot move.
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    with pytest.raises(FixtureError, match=f"^{flag} must be True or False; got "):
        problem.Solve(Q0, np.zeros(6), H, **{flag: value})
    assert problem.Solve(Q0, np.zeros(6), H, **{flag: np.bool_(flag == "input_valid")})


def test_an_unfinalized_plant_is_a_clear_error(tip, tip_kinematics):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(mixed_arm_sdf(), "sdf")
    with pytest.raises(ModelError, match=r"must be finalized first \(plant.Finalize\(\)\)"):
        VirtualFixtureProblem(plant, [line_along_x(tip, tip_kinematics)])


def test_frame_kinematics_refuses_a_q_of_the_wrong_size(arm, tip, tip_kinematics):
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    with pytest.raises(FixtureError, match=r"q must have shape \(7,\); got \(8,\)"):
        problem.FrameKinematics(np.r_[Q0, 0.0], tip.name)
    np.testing.assert_allclose(
        problem.FrameKinematics(list(Q0), tip.name).p_WF, tip_kinematics.p_WF
    )


def test_status_reasons_and_motion():
    assert Status.NEAR_SINGULAR.reason == "near_singular"
    assert Status.OK.moves and Status.RELAXED.moves
    assert not any(s.moves for s in Status if s not in (Status.OK, Status.RELAXED))


def test_safety_limits_are_validated():
    with pytest.raises(
        FixtureError, match="safety limits: max_input_speed must be a finite number > 0; got -1"
    ):
        SafetyLimits(max_input_speed=-1)
    with pytest.raises(FixtureError, match="min_singular_value must be a finite number ≥ 0"):
        SafetyLimits(min_singular_value=np.nan)


@pytest.mark.parametrize(
    "lower, upper, reading, out",
    [
        (-np.inf, 0.05, 0.12, False),  # 0.07 past its only limit: within 10 % of 1 m
        (-np.inf, 0.05, 0.2, True),  # 0.15 past it
        (-0.05, np.inf, -5.0, True),
        (-np.inf, np.inf, 1e9, False),  # no limit: no range to leave
    ],
)
def test_a_joint_limited_on_one_side_still_reads_out_of_range(lower, upper, reading, out):
    limits = JointLimits([lower, -1.0], [upper, 1.0], [1.0, 1.0], names=["stage", "j2"])
    why = limits.overrun(np.array([reading, 0.0]), 0.1)
    assert (why is not None) == out
    if out:
        assert why.startswith(f"joint 'stage' reads {reading:.6g}, beyond its limits")


def test_a_phase_of_the_wrong_type_is_an_error_and_one_out_of_range_a_hold(
    arm, tip, tip_kinematics
):
    problem = VirtualFixtureProblem(arm, [line_along_x(tip, tip_kinematics)])
    with pytest.raises(FixtureError, match="phase must be an int; got '0'"):
        problem.Solve(Q0, np.zeros(6), H, phase="0")
    held = problem.Solve(Q0, np.zeros(6), H, phase=5).report
    assert held.status == Status.INPUT_INVALID and held.message == "phase 5 is not in 0..0"
    with pytest.raises(FixtureError, match="phase must be an int; got 'a'"):
        problem.Errors(Q0, phase="a")  # had raised a raw TypeError from the range test
    assert np.isnan(problem.Errors(Q0, phase=5)[0]).all()


def test_frame_kinematics_of_no_task_frame_names_the_task_frames(arm, tip):
    """A plant frame's name (the tip's parent) had raised a bare KeyError: 'tool'."""
    problem = VirtualFixtureProblem(arm, [FollowInput("hand", tip)])
    with pytest.raises(
        FixtureError, match=r"^no task frame named 'tool' in the problem; valid choices: 'tip'$"
    ):
        problem.FrameKinematics(Q0, "tool")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"regularization": [1.0, 2.0]}, "regularization has 2 entries, expected 1"),
        ({"lower": ["a"]}, "lower must be numbers; got ['a']"),
        ({"rate": [None]}, "every rate limit must be finite and > 0"),
    ],
    ids=["regularization_length", "lower_text", "rate_none"],
)
def test_malformed_joint_limits_name_what_is_wrong(kwargs, message):
    # numpy's broadcast or conversion error had named nothing.
    arguments = {"lower": [-1.0], "upper": [1.0], "rate": [1.0], **kwargs}
    rest = {k: arguments.pop(k) for k in ("regularization",) if k in arguments}
    with pytest.raises(FixtureError, match=re.escape(f"joint limits: {message}")):
        JointLimits(arguments["lower"], arguments["upper"], arguments["rate"], **rest)
