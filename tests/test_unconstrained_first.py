"""FixtureProgram's unconstrained first try: the objective's own minimiser when no bound binds."""

import numpy as np

from vf_drake import FollowInput, JointLimits, StayOnPoint, VirtualFixtureProblem
from vf_drake.program import MAX_UNCONSTRAINED_BACKOFF

from mixed_arm import Q0

H = 1e-3
EPSILON = 1e-4


def _problem(arm, tip, centre, *, nominal="correct", **kw):
    ball = StayOnPoint("ball", tip, centre, tolerance=EPSILON, bounded_nominal=nominal)
    return VirtualFixtureProblem(
        arm, [ball, FollowInput("turn", tip, components="rotation")], **kw
    )


def _objective(problem, q, V, dq):
    """Σ ‖M Δq − t‖² + ‖W_q Δq‖² of the problem's objective at the step dq."""
    kinematics = problem.FrameKinematics(q, "tip")
    total = float(np.sum((problem.joint_limits.regularization * dq) ** 2))
    for fixture in problem.fixtures:
        rows = fixture.compute_rows(kinematics, V, H)
        residual = rows.objective_matrix @ dq - rows.objective_target
        total += fixture.weight * float(residual @ residual)
    return total


def test_with_no_bound_active_the_step_is_the_solvers_without_the_solver(arm, tip, tip_kinematics):
    fast = _problem(arm, tip, tip_kinematics.p_WF)
    solved = _problem(arm, tip, tip_kinematics.p_WF, unconstrained_first=False)
    q = Q0.copy()
    rng = np.random.default_rng(1)
    for _ in range(20):
        V = np.concatenate((0.05 * rng.standard_normal(3), 0.005 * rng.standard_normal(3)))
        a, b = fast.Solve(q, V, H).report, solved.Solve(q, V, H).report
        assert a.moves and b.moves
        assert not a.solver_called and b.solver_called
        J = fast.FrameKinematics(q, "tip").J_WF
        # The same motion of the tool, to the solver's tolerance, and no worse an objective.
        np.testing.assert_allclose(J @ a.dq, J @ b.dq, atol=1e-9)
        assert _objective(fast, q, V, a.dq) <= _objective(fast, q, V, b.dq) + 1e-15
        q = q + a.dq


def test_an_active_bound_goes_to_the_solver_and_still_holds(arm, tip, tip_kinematics):
    centre = tip_kinematics.p_WF
    # "follow": the objective pushes the tip out of the ball, so the bound must stop it.
    problem = _problem(arm, tip, centre, nominal="follow")
    q = Q0.copy()
    called = []
    out = np.array([0, 0, 0, 0.01, 0, 0])
    for _ in range(40):
        report = problem.Solve(q, out, H).report
        assert report.moves
        called.append(report.solver_called)
        q = q + report.dq
        distance = np.linalg.norm(problem.FrameKinematics(q, "tip").p_WF - centre)
        assert distance <= EPSILON + 2e-6
    # Inside the ball the first ticks need no solver; at its surface every tick does.
    assert not called[0] and all(called[-20:])
    # Pushed back in, the bound lets go and the first try returns within the backoff.
    back = []
    for _ in range(MAX_UNCONSTRAINED_BACKOFF + 2):
        report = problem.Solve(q, -out, H).report
        back.append(report.solver_called)
        q = q + report.dq
    assert not back[-1]


def test_without_regularisation_the_solver_decides(arm, tip, tip_kinematics):
    limits = JointLimits.FromPlant(arm, regularization=0.0)
    problem = _problem(arm, tip, tip_kinematics.p_WF, joint_limits=limits)
    report = problem.Solve(Q0, np.array([0, 0, 0.1, 0.001, 0, 0]), H).report
    # Q = 2MᵀM is singular for a redundant arm: no Cholesky step, the solver picks the step.
    assert report.moves and report.solver_called
