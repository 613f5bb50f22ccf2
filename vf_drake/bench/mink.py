"""The mink peer of the benchmark: ``solve_ik`` on an MJCF export of the same Drake plant.

Importing this module needs mink and mujoco (the optional extra ``bench``); the benchmark skips
the peer when the import fails. The problem is vf_drake's ball problem in mink's terms: a
FrameTask that moves the frame by the user's twist each tick (unit position and orientation
costs, and LM damping equal to our W_q², so the objectives match), the same polyhedral ball as a
custom :class:`mink.Limit`, ConfigurationLimit and VelocityLimit, solved with daqp (the QP
solver installed with the extra).
"""

import time

import mink
import mujoco
import numpy as np
from mink.exceptions import NoSolutionFound
from mink.lie import SE3, SO3

from vf_drake.bench.mjcf_export import ExportMjcf

#: The QP solver mink uses (through qpsolvers).
MINK_SOLVER = "daqp"


class PolyhedralBallLimit(mink.Limit):
    """Keeps a MuJoCo site inside the polyhedron ``{p : F (p − p_WC) ≤ ε}``, linearised.

    Each tick ``G Δq ≤ h`` with ``G = F J_p`` and ``h = ε − F (p − p_WC)``: the same rows as a
    polyhedral :class:`~vf_drake.fixtures.stay_on_point.StayOnPoint` (eq. 22.8, 22.9).

    Args:
        model: The MuJoCo model.
        site: The bounded site's name.
        center_W: p_WC, the ball's centre in world (m), shape (3,).
        tolerance: ε (m).
        facets: Unit facet normals F, shape (k, 3).
    """

    def __init__(self, model, site: str, center_W, tolerance: float, facets: np.ndarray):
        self._site = model.site(site).id
        self._center = np.asarray(center_W, dtype=float).copy()
        self._tolerance = float(tolerance)
        self._facets = np.asarray(facets, dtype=float)
        self._jacp = np.zeros((3, model.nv))

    def compute_qp_inequalities(self, configuration, dt) -> mink.Constraint:
        data = configuration.data
        mujoco.mj_jacSite(configuration.model, data, self._jacp, None, self._site)
        offset = data.site_xpos[self._site] - self._center
        return mink.Constraint(
            G=self._facets @ self._jacp, h=self._tolerance - self._facets @ offset
        )


class MinkStep:
    """One mink tick from Drake positions q: update, frame target, ``solve_ik``; returns Δq.

    Args:
        robot: The benchmark robot (:class:`~vf_drake.bench.setup.BenchRobot`).
        facets: The ball's facet normals, shape (k, 3).
        tolerance: ε (m).
        period: h (s).
    """

    def __init__(self, robot, facets, tolerance: float, period: float):
        export = ExportMjcf(robot.plant)
        self.export = export
        self.model = mujoco.MjModel.from_xml_string(export.xml)
        self.configuration = mink.Configuration(self.model)
        self.site = export.site_names[robot.frame.parent_frame]
        self.period = period
        self.task = mink.FrameTask(
            self.site, "site", position_cost=1.0, orientation_cost=1.0, gain=1.0
        )
        limits = robot.joint_limits
        rates = {
            name: limits.rate[i] for name, i in zip(export.joint_names, export.position_indices)
        }
        self.limits = [
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(self.model, rates),
            PolyhedralBallLimit(self.model, self.site, robot.p_WF0, tolerance, facets),
        ]
        # mink minimises ½‖W(JΔq + e)‖² + ½ damping‖Δq‖²; ours ‖JΔq − t‖² + ‖W_q Δq‖².
        self.damping = float(np.mean(limits.regularization**2))

    def __call__(self, q, V):
        h = self.period
        start = time.perf_counter()
        configuration = self.configuration
        configuration.update(self.export.to_mujoco(q))
        X_WF = configuration.get_transform_frame_to_world(self.site, "site")
        target = SE3.from_rotation_and_translation(
            SO3.exp(V[:3] * h) @ X_WF.rotation(), X_WF.translation() + V[3:] * h
        )
        self.task.set_target(target)
        try:
            velocity = mink.solve_ik(
                configuration,
                [self.task],
                h,
                MINK_SOLVER,
                damping=self.damping,
                limits=self.limits,
            )
        except NoSolutionFound:
            return np.zeros(len(q)), (time.perf_counter() - start) * 1e6, False
        elapsed = (time.perf_counter() - start) * 1e6
        return self.export.to_drake(velocity * h), elapsed, True
