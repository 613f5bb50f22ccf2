"""FixtureProgram: built once, updated in place, named bindings, solver choice, checks."""

import math

import numpy as np
import pytest

from vf_drake import (
    FixtureError,
    FixtureProgram,
    FollowInput,
    JointLimits,
    MaintainDirection,
    MoveAlongLine,
    SafetyLimits,
    SolverError,
    Status,
    StayOnPoint,
    VirtualFixtureProblem,
)
from vf_drake.fixtures import FixtureRows
from vf_drake.fixtures.base import RECOVERY_SHARE, Fixture
from vf_drake.program import SOLVERS

from mixed_arm import Q0
from tip_fixtures import line_along_x, point_at_tip

H = 1e-3


def test_every_binding_names_its_fixture(arm, tip, tip_kinematics):
    problem = VirtualFixtureProblem(arm, [point_at_tip(tip, tip_kinematics)])
    prog = problem.programs[0].prog
    descriptions = [b.evaluator().get_description() for b in prog.GetAllCosts()]
    descriptions += [b.evaluator().get_description() for b in prog.GetAllConstraints()]
    assert "objective: pivot, joint_regularization ‖W_q Δq‖²" in descriptions
    assert "pivot: cone bound" in descriptions
    assert "joint_limits: position and rate bounds" in descriptions


def test_program_is_built_once_and_only_updated(arm, tip, tip_kinematics):
    turn = FollowInput("turn", tip, components="rotation")
    # Every tick writes the program (the unconstrained first try would skip it).
    problem = VirtualFixtureProblem(
        arm, [point_at_tip(tip, tip_kinematics), turn], unconstrained_first=False
    )
    program = problem.programs[0]
    cone = program.prog.lorentz_cone_constraints()[0].evaluator()
    counts = (program.prog.num_vars(), len(program.prog.GetAllConstraints()))
    q = Q0.copy()
    problem.Solve(q, np.zeros(6), H)
    A_first = cone.A().toarray()
    for _ in range(20):
        q = q + problem.Solve(q, np.array([0, 0, 0.5, 0, 0, 0]), H).report.dq
    assert (program.prog.num_vars(), len(program.prog.GetAllConstraints())) == counts
    # The same binding now holds the new configuration's Jacobian rows.
    assert program.prog.lorentz_cone_constraints()[0].evaluator().A().shape == A_first.shape
    assert not np.allclose(cone.A().toarray(), A_first)


def test_polyhedral_bounds_count_rows_like_the_paper(arm, tip, tip_kinematics):
    fixture = point_at_tip(tip, tip_kinematics, representation="polyhedral", facets=(3, 3))
    program = VirtualFixtureProblem(arm, [fixture]).programs[0]
    assert program.num_constraint_rows == 9


def test_unknown_solver_lists_the_choices(arm, tip, tip_kinematics):
    limits = JointLimits.FromPlant(arm)
    with pytest.raises(SolverError, match=r"unknown solver 'cplex'; valid choices: 'clarabel'"):
        FixtureProgram([point_at_tip(tip, tip_kinematics)], limits, solver="cplex")


def test_osqp_refuses_exact_cones(arm, tip, tip_kinematics):
    limits = JointLimits.FromPlant(arm)
    with pytest.raises(SolverError, match=r"'osqp' cannot hold the exact .* \['pivot'\]"):
        FixtureProgram([point_at_tip(tip, tip_kinematics)], limits, solver="osqp")


@pytest.mark.parametrize("solver", ["osqp", "clarabel", "scs"])
def test_each_solver_holds_polyhedral_bounds_to_a_micrometre(arm, tip, tip_kinematics, solver):
    k = tip_kinematics
    line = MoveAlongLine(
        "line", tip, ([*k.p_WF], [1.0, 0.0, 0.0]), representation="polyhedral", facets=16
    )
    problem = VirtualFixtureProblem(arm, [line], solver=solver)
    q = Q0.copy()
    rng = np.random.default_rng(0)
    for _ in range(50):
        V = np.r_[0, 0, 0, rng.normal(size=3) * 0.005]
        result = problem.Solve(q, V, H)
        assert result.report.status == Status.OK, result.report.message
        q = q + result.report.dq
        assert line.error(problem.FrameKinematics(q, "tip")) <= line.tolerance * 1.09 + 1e-6


def test_duplicate_fixture_names_are_refused(arm, tip, tip_kinematics):
    limits = JointLimits.FromPlant(arm)
    a = point_at_tip(tip, tip_kinematics)
    b = point_at_tip(tip, tip_kinematics)
    with pytest.raises(FixtureError, match=r"fixture names must be unique; repeated: \['pivot'\]"):
        FixtureProgram([a, b], limits)


def _rows(n, *, target=0.0, offset=0.0, bound=None):
    M = np.eye(3, n)
    return FixtureRows(
        M, np.full(3, target), M if bound is None else bound, np.full(3, offset), 0.0
    )


def test_non_finite_rows_hold_and_name_the_fixture(arm, tip, tip_kinematics):
    program = VirtualFixtureProblem(arm, [point_at_tip(tip, tip_kinematics)]).programs[0]
    report = program.Solve([_rows(7, target=np.nan)], Q0, H)
    assert report.status == Status.NON_FINITE
    assert report.fixtures == ("pivot",)
    np.testing.assert_array_equal(report.dq, 0.0)


def test_conflicting_strict_bounds_are_infeasible_and_named(arm, tip, tip_kinematics):
    k = tip_kinematics
    near = StayOnPoint("near", tip, k.p_WF, recovery="strict")
    far = StayOnPoint("far", tip, k.p_WF + [0.0, 0.0, 0.01], recovery="strict")
    problem = VirtualFixtureProblem(arm, [near, far])
    report = problem.Solve(Q0, np.zeros(6), H).report
    assert report.status == Status.INFEASIBLE
    assert report.fixtures == ("far",)
    assert "no step satisfies every bound" in report.message


def test_rate_limits_bound_every_step(arm, tip, tip_kinematics):
    problem = VirtualFixtureProblem(arm, [point_at_tip(tip, tip_kinematics)])
    rate = problem.joint_limits.rate
    for seed in range(10):
        V = np.random.default_rng(seed).normal(size=6) * [1.5, 1.5, 1.5, 0.05, 0.05, 0.05]
        dq = problem.Solve(Q0, V, H).report.dq
        assert np.all(np.abs(dq) <= rate * H * (1 + 1e-6) + 1e-12)


def test_a_rate_limit_given_by_joint_name_replaces_the_models(arm, tip, tip_kinematics):
    model = JointLimits.FromPlant(arm).rate
    limits = JointLimits.FromPlant(arm, rates={"j3": 0.02}, rate_scale=0.5)
    expected = model * 0.5
    expected[2] = 0.01  # j3's own 0.02 rad/s, scaled like the rest
    np.testing.assert_array_equal(limits.rate, expected)
    problem = VirtualFixtureProblem(arm, [point_at_tip(tip, tip_kinematics)], joint_limits=limits)
    for seed in range(5):
        V = np.random.default_rng(seed).normal(size=6) * [1.5, 1.5, 1.5, 0.05, 0.05, 0.05]
        assert abs(problem.Solve(Q0, V, H).report.dq[2]) <= 0.01 * H * (1 + 1e-6)
    with pytest.raises(
        FixtureError, match=r"cannot set a rate limit: no joint 'j9'; valid choices"
    ):
        JointLimits.FromPlant(arm, rates={"j9": 1.0})


def test_a_rate_limit_above_the_models_own_is_refused(arm):
    model = JointLimits.FromPlant(arm).rate
    assert JointLimits.FromPlant(arm, rates={"j3": model[2]}).rate[2] == model[2]  # equal: taken
    with pytest.raises(FixtureError) as info:
        JointLimits.FromPlant(arm, rates={"j3": 2 * model[2]})
    assert str(info.value) == (
        f"joint limits: cannot set a rate limit: {2 * model[2]:g} for joint 'j3' is above the "
        f"model's own velocity limit, {model[2]:g} (rad/s or m/s); a rate limit may only "
        "tighten the model's, or give one where the model has none"
    )


@pytest.mark.parametrize("scale", [1.5, 0.0])
def test_a_rate_scale_outside_zero_to_one_is_refused(arm, scale):
    """A rate_scale of 10 had raised every joint's rate limit tenfold above the model's."""
    with pytest.raises(FixtureError) as info:
        JointLimits.FromPlant(arm, rate_scale=scale)
    assert str(info.value) == (
        "joint limits: rate_scale must be in (0, 1], as it may only tighten the model's "
        f"velocity limits; got {scale!r}"
    )


def test_joint_outside_its_range_may_only_come_back(arm, tip, tip_kinematics):
    limits = JointLimits.FromPlant(arm)
    q = Q0.copy()
    q[1] = limits.upper[1] + 0.01  # prismatic j2 beyond its upper limit
    lo, hi = limits.step_bounds(q, H)
    assert hi[1] == 0.0 and lo[1] < 0.0
    problem = VirtualFixtureProblem(arm, [point_at_tip(tip, tip_kinematics, tolerance=1.0)])
    dq = problem.Solve(q, np.r_[0, 0, 0, 0, 0, 0.05], H).report.dq
    assert dq[1] <= 1e-12


def test_scaled_program_solves_tiny_and_large_periods_alike(arm, tip, tip_kinematics):
    # Internal scaling (SPEED_SCALE) keeps the solver's tolerances meaningful for any period.
    fixture = line_along_x(tip, tip_kinematics)
    problem = VirtualFixtureProblem(arm, [fixture])
    for period in (1e-4, 1e-3, 0.04, 0.15):
        speed = 0.002
        result = problem.Solve(Q0, np.r_[0, 0, 0, speed, 0, 0], period)
        assert result.report.status == Status.OK
        moved = (tip_kinematics.J_WF @ result.report.dq)[3]
        assert moved == pytest.approx(speed * period, rel=0.02)


def test_solver_table_lists_cone_support():
    assert SOLVERS["clarabel"][1] is True
    assert SOLVERS["osqp"][1] is False
    assert math.isfinite(len(SOLVERS))


class _TwoFloors(Fixture):  # two one-sided rows, e ≥ 0
    bound_dimension = 2
    bound_kind = "interval"
    checks_rank = False

    def interval(self):
        return (0.0, math.inf)

    def compute_rows(self, kinematics, V_desired, period):
        raise NotImplementedError  # the test passes the rows


@pytest.mark.parametrize("approach_time", [0.0, 10 * H])
def test_a_damped_approach_acts_row_by_row_beside_a_row_that_recovers(tip, approach_time):
    """Row 0 is 0.1 mm outside (it closes in by half a tick's correction), row 1 is 1 mm inside
    and pushed
    toward its limit at 2 mm a tick: hard, it goes to the limit; damped (τ = 10 h), it closes a
    tenth of its gap — although the other row is recovering."""
    floors = _TwoFloors("floors", tip, tolerance=0.0, approach_time=approach_time)
    limits = JointLimits([-1.0, -1.0], [1.0, 1.0], [10.0, 10.0])
    program = FixtureProgram([floors], limits)
    rows = FixtureRows(
        np.eye(2), np.array([-2e-3, -2e-3]), np.eye(2), np.array([-1e-4, 1e-3]), 0.0
    )
    report = program.Solve([rows], np.zeros(2), H)
    assert report.status == Status.OK, report.message
    closing = RECOVERY_SHARE * floors.correction_speed * H  # row 0: 5 µm back in, not out
    assert report.dq[0] == pytest.approx(closing, abs=1e-9)
    expected = -1e-4 if approach_time else -1e-3  # row 1: 1 − h/τ of its gap kept, or none
    assert report.dq[1] == pytest.approx(expected, abs=1e-9)


class _OneRow(Fixture):
    """|C Δq + d| ≤ ε in one row, the rows given to Solve directly."""

    bound_dimension = 1

    def compute_rows(self, kinematics, V_desired, period):
        raise NotImplementedError


@pytest.mark.parametrize("bound_tolerance", [1e-6, 1e-12])
def test_a_fast_step_clipped_onto_the_box_still_holds_the_bound(tip, bound_tolerance):
    """A case the review found: the active-set step holds the row and joint 0 sits a rounding
    error past its box; clipped onto the box, the row moves 1.2e-9 out — more than the slack the
    check had allowed. The rows are checked at the step returned: within ``bound_tolerance``,
    as a solver's step is, whoever answers."""
    rate = [0.004702534576988491, 0.008931711672468548, 0.41125443242825865]
    limits = JointLimits(-np.ones(3), np.ones(3), rate, regularization=1e-6)
    q = np.array([0.9229272493605518, 0.023838382577840322, 1.0])
    rows = FixtureRows(
        np.array([[0.24037598276992161, 0.13722355379943724, -0.03037932855863903]]),
        np.array([3.556489065277372e-05]),
        np.array([[0.04419617667505758, 0.6738501700823271, 0.07882298053393803]]),
        np.array([-5.338018949566347e-07]),
        0.0,
    )
    row = _OneRow("row", tip, tolerance=1e-5, recovery="strict")
    safety = SafetyLimits(min_singular_value=0.0, bound_tolerance=bound_tolerance)
    report = FixtureProgram([row], limits, safety=safety).Solve([rows], q, H)
    assert report.status == Status.OK, report.message
    e = float((rows.bound_matrix @ report.dq + rows.bound_offset)[0])
    assert abs(e) - 1e-5 <= bound_tolerance


class _Tube(Fixture):
    """A user's 2-D bound whose rows are given by the test."""

    bound_dimension = 2

    def compute_rows(self, kinematics, V_desired, period):
        raise NotImplementedError


@pytest.mark.parametrize(
    "field, value, shape",
    [
        ("bound_offset", np.zeros(1), "(1,); expected (2,)"),  # had bounded the wrong rows
        ("bound_offset", np.float64(0.0), "(); expected (2,)"),
        ("objective_target", np.zeros(1), "(1,); expected (3,)"),
        ("bound_matrix", np.zeros((3, 2)), "(3, 2); expected (2, 2)"),
        ("objective_matrix", np.zeros((3, 5)), "(3, 5); expected (3, 2)"),
    ],
)
def test_a_fixture_whose_rows_are_misshapen_is_named(tip, field, value, shape):
    limits = JointLimits([-1.0, -1.0], [1.0, 1.0], [10.0, 10.0])
    program = FixtureProgram([_Tube("tube", tip, tolerance=1e-3)], limits)
    good = dict(
        objective_matrix=np.eye(3, 2),
        objective_target=np.zeros(3),
        bound_matrix=np.eye(2),
        bound_offset=np.zeros(2),
        error=0.0,
    )
    assert program.Solve([FixtureRows(**good)], np.zeros(2), H).status == Status.OK
    rows = FixtureRows(**{**good, field: value})
    with pytest.raises(FixtureError) as info:
        program.Solve([rows], np.zeros(2), H)
    assert str(info.value) == (
        f"fixture 'tube': compute_rows returned {field} of shape {shape} "
        "(bound_dimension 2, 2 joints)"
    )


class _ObjectiveOnly(Fixture):
    """An objective-only ingredient; its rows are given to Solve directly."""

    bound_dimension = 0

    def compute_rows(self, kinematics, V_desired, period):
        raise NotImplementedError


def test_an_active_set_step_short_of_the_rows_it_holds_is_left_to_the_solver(tip):
    """A case the review found: Q as ill-conditioned as the fast path admits (κ ≈ 1e12), only
    the joint box active. Held at equality, the box rows were missed by 4.5e-5 of the step, so
    the step lay inside the box, passed, and was reported as the optimum; now the rows held must
    be on their bounds, and the solver decides."""
    rate = [0.6146867490865527, 0.0013648808340184684]
    limits = JointLimits([-1.0, -1.0], [1.0, 1.0], rate, regularization=1e-6)
    q = np.array([-0.3123445436514882, -0.2527226483513272])
    M = np.array([[0.7634456303097622, 0.517311514209791]])
    t = np.array([-0.0012037697360522336])
    program = FixtureProgram([_ObjectiveOnly("objective", tip, tolerance=0.0)], limits)
    report = program.Solve([FixtureRows(M, t, np.zeros((0, 2)), np.zeros(0), 0.0)], q, H)
    assert report.status == Status.OK, report.message
    assert report.solver_called


def test_a_point_held_on_its_bound_while_the_tool_turns_does_not_ratchet_out(arm, tip):
    """The review's case: a pivot at the tip, the user turning the tool at 1 rad/s, faster than
    half the arm's rates allow about the pivot. The pivot reaches its 0.1 mm bound, where each
    step's second-order term carries it a little past; a bound at the current error then let
    it ratchet out (116 µm after 0.5 s). Closing in on the tolerance keeps it within a tick's
    second-order term."""
    problem = VirtualFixtureProblem(arm, [FollowInput("turn", tip, components="rotation")])
    p_W0 = problem.FrameKinematics(Q0, "tip").p_WF
    pivot = StayOnPoint("pivot", tip, p_W0, tolerance=1e-4)
    problem = VirtualFixtureProblem(
        arm,
        [pivot, FollowInput("turn", tip, components="rotation")],
        joint_limits=JointLimits.FromPlant(arm, rate_scale=0.5),
    )
    q, errors = Q0.copy(), []
    for _ in range(500):
        result = problem.Solve(q, np.r_[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], H)
        assert result.report.status == Status.OK, result.report.message
        q = q + result.report.dq
        errors.append(np.linalg.norm(problem.FrameKinematics(q, "tip").p_WF - p_W0))
    assert max(errors) > 0.99e-4  # the bound was reached
    assert max(errors) < 1e-4 + 1e-6


def test_a_bound_that_cannot_close_in_need_only_not_grow(tip):
    """Row 0 is 0.1 mm outside and only joint 0 moves it, but joint 0 sits on its lower limit,
    the way back in: closing in leaves no step, so the bound falls back to the current error
    (the robot may still move, on joint 1) rather than holding."""
    limits = JointLimits([-1.0, -1.0], [1.0, 1.0], [10.0, 10.0])
    row = _OneRow("row", tip, tolerance=0.0)
    rows = FixtureRows(
        np.eye(2), np.array([1e-3, 2e-3]), np.array([[1.0, 0.0]]), np.array([1e-4]), 0.0
    )  # the objective pushes row 0 further out, as another fixture's might
    report = FixtureProgram([row], limits).Solve([rows], np.array([-1.0, 0.0]), H)
    assert report.status == Status.OK, report.message
    assert report.dq[0] == pytest.approx(0.0, abs=1e-9)  # no further out, and no way in
    assert report.dq[1] == pytest.approx(2e-3, rel=1e-3)
    # Off its limit, the same row closes in by half a tick's correction.
    report = FixtureProgram([row], limits).Solve([rows], np.array([0.0, 0.0]), H)
    assert report.status == Status.OK, report.message
    assert report.dq[0] == pytest.approx(-RECOVERY_SHARE * row.correction_speed * H, abs=1e-9)


@pytest.mark.parametrize("hand_weight", [4.0, 100.0])
def test_closing_in_that_the_objective_rates_worse_than_standing_still_falls_back(
    arm, tip, hand_weight
):
    """The review's case: a pivot 0.4 mm outside its tolerance beside a heavier FollowInput
    with no input. Closing in forces motion the hand's term resists, so the step's residual is
    worse than standing still's: the tick had held (RESIDUAL_TOO_LARGE), every tick alike. It
    falls back to "need only not grow", and the robot moves as without closing in."""
    p_W0 = VirtualFixtureProblem(arm, [FollowInput("f", tip)]).FrameKinematics(Q0, "tip").p_WF
    target = p_W0 + [5e-4, 0.0, 0.0]
    pivot = StayOnPoint("pivot", tip, target, tolerance=1e-4)
    problem = VirtualFixtureProblem(arm, [pivot, FollowInput("hand", tip, weight=hand_weight)])
    q, called = Q0.copy(), 0
    for _ in range(100):
        report = problem.Solve(q, np.zeros(6), H).report
        assert report.status == Status.OK, report.message
        called += report.solver_called
        q = q + report.dq
    error = np.linalg.norm(problem.FrameKinematics(q, "tip").p_WF - target)
    assert error < 5e-4  # came in, a little
    # The fallback's second solve is skipped on the ticks after it (a backoff), so a blocked
    # close-in does not cost two solves every tick.
    assert called < 30


def test_a_polyhedral_bound_beyond_its_capture_does_not_close_in(arm, tip):
    """Beyond its capture distance (2 mm) by its error's size, a polyhedral pivot's facets read
    it 11 % less where the error lies between facet normals, inside its capture: it had closed
    in and, beside a MaintainDirection correcting a 3° tilt, dragged the tip 2.2 mm to the
    misplaced point with no input. The capture test takes the size, as the objective's does."""
    from vf_drake.polyhedra import facets_for

    k0 = VirtualFixtureProblem(arm, [FollowInput("f", tip)]).FrameKinematics(Q0, "tip")
    facets = facets_for(3, (5, 8))
    rng = np.random.default_rng(0)
    U = rng.normal(size=(20000, 3))
    U /= np.linalg.norm(U, axis=1)[:, None]
    u = U[np.argmin((U @ facets.T).max(axis=1))]  # between facet normals
    pivot = StayOnPoint(
        "pivot",
        tip,
        k0.p_WF - 2.2e-3 * u,
        tolerance=1e-4,
        representation="polyhedral",
        facets=(5, 8),
    )
    side = np.cross(k0.axis_W, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    tilted = math.cos(math.radians(3)) * k0.axis_W + math.sin(math.radians(3)) * side
    upright = MaintainDirection("upright", tip, tilted, tolerance=math.radians(0.1))
    problem = VirtualFixtureProblem(arm, [pivot, upright])
    q = Q0.copy()
    for _ in range(300):
        report = problem.Solve(q, np.zeros(6), H).report
        assert report.status == Status.OK, report.message
        q = q + report.dq
    assert np.linalg.norm(problem.FrameKinematics(q, "tip").p_WF - k0.p_WF) < 1e-5
