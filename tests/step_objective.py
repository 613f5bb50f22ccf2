"""The objective of a VirtualFixtureProblem's step, recomputed from each fixture's own rows."""

import numpy as np


def objective(problem, q, V, h, dq) -> float:
    """Returns Σ w ‖M Δq − t‖² + ‖W_q Δq‖² of the problem's objective at q for the step dq.

    V is the user's twist at the problem's command frame; each fixture's rows take the same
    rigid motion at its own frame (the frames it is used with are all on the command frame's
    body; a frame on another body would take a zero twist).
    """
    p_WC = problem.FrameKinematics(q, problem.command_frame.name).p_WF
    total = float(np.sum((problem.joint_limits.regularization * dq) ** 2))
    for f in problem.fixtures:
        kinematics = problem.FrameKinematics(q, f.frame.name)
        V_F = V.copy()
        V_F[3:] += np.cross(V[:3], kinematics.p_WF - p_WC)  # the same rigid motion here
        rows = f.compute_rows(kinematics, V_F, h)
        residual = rows.objective_matrix @ dq - rows.objective_target
        total += f.weight * float(residual @ residual)
    return total
