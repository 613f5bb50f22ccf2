"""The active-set steps: exact answers for guessed active bounds, against Clarabel's."""

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver, MathematicalProgram
from scipy.linalg.lapack import dposv

from vf_drake import FollowInput, JointLimits, StayOnPoint, VirtualFixtureProblem
from vf_drake.active_set import SPHERE_TOLERANCE, EqualityStep, SphereStep

from mixed_arm import Q0

H = 1e-3
EPSILON = 1e-4


def _random_program(rng, n=7):
    """A random strictly convex objective ½xᵀQx − mᵀx; returns Q, m, Q's factor and x₀."""
    M = rng.normal(size=(6, n))
    Q = 2.0 * M.T @ M + 1e-2 * np.eye(n)
    m = rng.normal(size=n)
    factor, x0, info = dposv(Q, m)
    assert info == 0
    return Q, m, factor, x0


def _clarabel_in_ball(Q, m, C, d, radius):
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(len(m))
    prog.AddQuadraticCost(Q, -m, x, True)
    prog.AddLorentzConeConstraint(np.vstack((np.zeros(len(m)), C)), np.r_[radius, d], x)
    result = ClarabelSolver().Solve(prog)
    assert result.is_success()
    return result.GetSolution(x)


@pytest.mark.parametrize("seed", range(12))
def test_the_sphere_step_is_clarabels_optimum_on_the_sphere(seed):
    rng = np.random.default_rng(seed)
    Q, m, factor, x0 = _random_program(rng)
    C, d = rng.normal(size=(3, 7)), rng.normal(size=3)
    radius = 0.2 * np.linalg.norm(C @ x0 + d)  # x₀ well outside the ball
    x, mu = SphereStep(factor, x0, C, d, radius)
    assert mu > 0
    assert abs(np.linalg.norm(C @ x + d) - radius) <= 10 * SPHERE_TOLERANCE * radius
    # Stationarity of ½xᵀQx − mᵀx + μ/2 (‖Cx + d‖² − ρ²).
    np.testing.assert_allclose(Q @ x - m + mu * C.T @ (C @ x + d), 0, atol=1e-9)
    reference = _clarabel_in_ball(Q, m, C, d, radius)
    objective = lambda v: 0.5 * v @ Q @ v - m @ v  # noqa: E731
    assert objective(x) <= objective(reference) + 1e-9 * abs(objective(reference))
    np.testing.assert_allclose(x, reference, atol=1e-4 * np.abs(reference).max())


def test_the_sphere_step_refuses_a_start_inside_the_ball():
    rng = np.random.default_rng(0)
    _, _, factor, x0 = _random_program(rng)
    C, d = rng.normal(size=(3, 7)), rng.normal(size=3)
    assert SphereStep(factor, x0, C, d, 2.0 * np.linalg.norm(C @ x0 + d)) is None


@pytest.mark.parametrize("radius", [1e-160, 1e-300, 5e-324])
def test_the_sphere_step_leaves_a_ball_too_small_for_floats_to_the_solver(radius):
    rng = np.random.default_rng(0)
    _, _, factor, x0 = _random_program(rng)
    C, d = rng.normal(size=(3, 7)), rng.normal(size=3)
    assert SphereStep(factor, x0, C, d, radius) is None  # ‖y‖³ underflowed: a ZeroDivisionError


def test_a_line_tolerance_too_small_for_floats_ticks_and_holds_the_line(arm, tip, tip_kinematics):
    from vf_drake import MoveAlongLine
    from vf_drake.fixtures import Line

    line = Line(tip_kinematics.p_WF, [1.0, 0.0, 0.0])  # through the tip, along x
    problem = VirtualFixtureProblem(arm, [MoveAlongLine("line", tip, line, tolerance=1e-300)])
    q = Q0.copy()
    for _ in range(5):  # pushed across the line and along it; no tick raises
        report = problem.Solve(q, np.r_[0, 0, 0, 0.01, 0.01, 0], H).report
        assert report.moves, report.message
        q = q + report.dq
    p_WF = problem.FrameKinematics(q, "tip").p_WF
    assert p_WF[0] - line.point_W[0] > 1e-5  # it slid along the line
    assert np.hypot(*(p_WF - line.point_W)[1:]) < 1e-9  # and stayed on it


def test_the_equality_step_is_the_kkt_point_of_its_rows():
    rng = np.random.default_rng(3)
    Q, m, factor, x0 = _random_program(rng)
    A, g = rng.normal(size=(3, 7)), rng.normal(size=3)
    x, nu = EqualityStep(factor, x0, A, g)
    np.testing.assert_allclose(A @ x, g, atol=1e-12)
    np.testing.assert_allclose(Q @ x - m, A.T @ nu, atol=1e-10)


def test_the_equality_step_refuses_dependent_rows():
    rng = np.random.default_rng(4)
    _, _, factor, x0 = _random_program(rng)
    row = rng.normal(size=7)
    assert EqualityStep(factor, x0, np.vstack((row, row)), np.array([1.0, 2.0])) is None


def _steps_side_by_side(fast, solved, q, V, ticks, frame="tip"):
    """Runs both problems from the same q for ``ticks`` ticks; returns the fast one's reports."""
    reports = []
    for _ in range(ticks):
        a, b = fast.Solve(q, V, H).report, solved.Solve(q, V, H).report
        assert a.moves and b.moves, (a.message, b.message)
        J = fast.FrameKinematics(q, frame).J_WF
        # The solver's step, to its tolerance (~10 nm of tool motion).
        np.testing.assert_allclose(J @ a.dq, J @ b.dq, rtol=0, atol=1e-8)
        reports.append(a)
        q = q + a.dq
    return reports, q


def test_violated_facets_are_held_at_equality_without_the_solver(arm, tip, tip_kinematics):
    centre = tip_kinematics.p_WF

    def problem(**kw):
        ball = StayOnPoint(
            "ball",
            tip,
            centre,
            tolerance=EPSILON,
            bounded_nominal="follow",
            representation="polyhedral",
            facets=(8, 4),
        )
        return VirtualFixtureProblem(
            arm, [ball, FollowInput("turn", tip, components="rotation")], **kw
        )

    fast, solved = problem(), problem(unconstrained_first=False)
    reports, q = _steps_side_by_side(
        fast, solved, Q0.copy(), np.array([0, 0, 0, 0.01, 0.003, 0]), 30
    )
    # At the polyhedron's surface the facets the push crosses are held, and the tip stays in.
    assert sum(not r.solver_called for r in reports[15:]) >= 10
    kinematics = fast.FrameKinematics(q, "tip")
    facets = fast.programs[0]._slots[0].facets
    assert float((facets @ (kinematics.p_WF - centre)).max()) <= EPSILON + 1e-9


def test_the_joint_rate_box_is_held_at_equality_without_the_solver(arm, tip):
    limits = JointLimits.FromPlant(arm, rate_scale=0.01)

    def problem(**kw):
        return VirtualFixtureProblem(arm, [FollowInput("free", tip)], joint_limits=limits, **kw)

    fast, solved = problem(), problem(unconstrained_first=False)
    V = np.array([0.2, 0, 0, 0.02, 0, 0.01])
    reports, _ = _steps_side_by_side(fast, solved, Q0.copy(), V, 10)
    assert not any(r.solver_called for r in reports)
    for r in reports:
        assert np.all(np.abs(r.dq) <= limits.rate * H * (1 + 1e-12))
    # The box binds: some joint moves at its rate limit.
    assert any(np.isclose(np.abs(r.dq), limits.rate * H, rtol=1e-9).any() for r in reports)
