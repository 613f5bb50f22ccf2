"""FixtureProgram's steps without the solver: the objective's minimiser, the active-set guess."""

import numpy as np

from vf_drake import FollowInput, JointLimits, StayOnPoint, VirtualFixtureProblem
from vf_drake.fixtures.base import FixtureRows
from vf_drake.program import MAX_UNCONSTRAINED_BACKOFF

from mixed_arm import Q0
from step_objective import objective

H = 1e-3
EPSILON = 1e-4


def _problem(arm, tip, centre, *, nominal="correct", **kw):
    ball = StayOnPoint("ball", tip, centre, tolerance=EPSILON, bounded_nominal=nominal)
    return VirtualFixtureProblem(
        arm, [ball, FollowInput("turn", tip, components="rotation")], **kw
    )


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
        assert objective(fast, q, V, H, a.dq) <= objective(fast, q, V, H, b.dq) + 1e-15
        q = q + a.dq


def test_an_active_ball_is_held_on_its_sphere_without_the_solver(arm, tip, tip_kinematics):
    centre = tip_kinematics.p_WF
    # "follow": the objective pushes the tip out of the ball, so the bound must stop it.
    problem = _problem(arm, tip, centre, nominal="follow")
    solved = _problem(arm, tip, centre, nominal="follow", unconstrained_first=False)
    q = Q0.copy()
    out = np.array([0, 0, 0, 0.01, 0, 0])
    distances = []
    for _ in range(40):
        report, reference = problem.Solve(q, out, H).report, solved.Solve(q, out, H).report
        assert report.moves and not report.solver_called
        kinematics = problem.FrameKinematics(q, "tip")
        J = kinematics.J_WF
        # The bound on the linearised motion holds to rounding, not to the solver's 1e-6; past
        # ε (by the last step's curvature) the bound is the error now ("approach" recovery).
        radius = max(EPSILON, np.linalg.norm(kinematics.p_WF - centre))
        assert np.linalg.norm(kinematics.p_WF + J[3:] @ report.dq - centre) <= radius + 1e-15
        # The solver's step to its tolerance (Clarabel's 1e-6 of the 10 µm unit: ~10 nm), and
        # no worse an objective.
        np.testing.assert_allclose(J @ report.dq, J @ reference.dq, rtol=0, atol=1e-8)
        assert objective(problem, q, out, H, report.dq) <= (
            objective(problem, q, out, H, reference.dq) + 1e-15
        )
        q = q + report.dq
        distances.append(np.linalg.norm(problem.FrameKinematics(q, "tip").p_WF - centre))
    # The tip reached the sphere and stays on it (beyond it only by the step's curvature).
    assert max(distances) <= EPSILON + 1e-9
    assert distances[-1] >= EPSILON - 1e-9
    # Pushed back in, the bound lets go and the step is again the objective's own minimiser.
    report = problem.Solve(q, -out, H).report
    assert report.moves and not report.solver_called


def test_a_guess_the_active_set_cannot_answer_goes_to_the_solver(arm, tip, tip_kinematics):
    # Joint rates so low that a push out of the ball meets the joint box and the sphere at once:
    # no closed-form step for a sphere with linear rows, so the solver decides — and holds both.
    limits = JointLimits.FromPlant(arm, rate_scale=0.01)
    centre = tip_kinematics.p_WF
    problem = _problem(arm, tip, centre, nominal="follow", joint_limits=limits)
    q = Q0.copy()
    called = []
    for _ in range(60):
        report = problem.Solve(q, np.array([0, 0, 0, 0.01, 0, 0]), H).report
        assert report.moves
        called.append(report.solver_called)
        q = q + report.dq
        distance = np.linalg.norm(problem.FrameKinematics(q, "tip").p_WF - centre)
        assert distance <= EPSILON + 2e-6
        assert np.all(np.abs(report.dq) <= limits.rate * H * (1 + 1e-9))
    assert sum(called) >= 20
    # Pushed back in, the bounds let go and the first try returns within its backoff.
    back = []
    for _ in range(MAX_UNCONSTRAINED_BACKOFF + 2):
        report = problem.Solve(q, np.array([0, 0, 0, -0.01, 0, 0]), H).report
        back.append(report.solver_called)
        q = q + report.dq
    assert not back[-1]


def test_without_regularisation_the_solver_decides(arm, tip, tip_kinematics):
    limits = JointLimits.FromPlant(arm, regularization=0.0)
    problem = _problem(arm, tip, tip_kinematics.p_WF, joint_limits=limits)
    report = problem.Solve(Q0, np.array([0, 0, 0.1, 0.001, 0, 0]), H).report
    # Q = 2MᵀM is singular for a redundant arm: no Cholesky step, the solver picks the step.
    assert report.moves and report.solver_called


class _BoundOnly(StayOnPoint):
    """VF1's bound with no objective rows: nothing in the objective sees the step."""

    def compute_rows(self, kinematics, V_desired, period):
        rows = super().compute_rows(kinematics, V_desired, period)
        return FixtureRows(
            np.zeros((0, len(Q0))), np.zeros(0), rows.bound_matrix, rows.bound_offset, rows.error
        )


def test_a_non_finite_step_from_lapack_is_never_taken(arm, tip, tip_kinematics, monkeypatch):
    """Were the Cholesky solve to return NaN with success, no bound and no objective row would
    notice (NaN fails every comparison); the step's own norm does, and the solver decides."""
    import vf_drake.program as program

    real = program.dposv

    def nan_step(Q, b):
        factor, x, info = real(Q, b)
        return factor, np.full_like(x, np.nan), info

    monkeypatch.setattr(program, "dposv", nan_step)
    problem = VirtualFixtureProblem(
        arm, [_BoundOnly("ball", tip, tip_kinematics.p_WF, tolerance=EPSILON)]
    )
    report = problem.Solve(Q0, np.zeros(6), H).report
    assert report.solver_called
    assert np.all(np.isfinite(report.dq))
