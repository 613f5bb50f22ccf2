"""Application 2 (§22.4.2): a virtual remote centre of motion — VF1 at the tip, VF4 as a cone.

The tool tip pivots on a point P_t other than any mechanical RCM while the surgeon sweeps the
shaft around a direction d̂_a at a fixed angle γ. The paper: d_a = [0, −0.2, 1], γ = 15°,
P_t = [0, 0, −10] mm from the mechanical RCM, tolerances 0.1 mm and 0.2°; measured with the
encoders over five trials, 0.01 ± 0.01 mm and 0.03 ± 0.02°.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from vf_drake.checks import positive, vector
from vf_drake.errors import FixtureError, ScenarioError
from vf_drake.fixtures import RotateAroundLine, StayOnPoint
from vf_drake.geometry import unit
from vf_drake.problem import Phase
from vf_drake.tasks.base import Series, Task, Visual


@dataclass
class VirtualRcmTask:
    """Settings of the virtual RCM task (SI unless the key says ``_deg``).

    Attributes:
        tip_frame: The task frame at the tool tip; its axis is the tool axis, pointing toward
            the tip.
        pivot: P_t in ``pivot_frame`` (m).
        pivot_frame: A frame of the scene at q0 (e.g. the robot's ``rcm``); empty = world.
        direction: The cone's axis d̂ for the tool axis, in world. The paper's
            d_a = [0, −0.2, 1] is for a shaft axis pointing away from the tip; with our tool
            axis (toward the tip) that cone is about [0, 0.2, −1].
        cone_angle_deg: γ (deg).
        tolerance: ε of the pivot (m).
        tolerance_deg: ε of the cone angle (deg).
        representation: ``exact`` or ``polyhedral`` for the pivot's sphere.
        sweep_period: The surgeon's time per revolution of the sweep (s).
        shaft_point: Distance from the tip up the shaft of the point drawn in the Fig. 22.8
            plot (m).
    """

    tip_frame: str = "tool_tip"
    pivot: list[float] = field(default_factory=lambda: [0.0, 0.0, -0.010])
    pivot_frame: str = "rcm"
    direction: list[float] = field(default_factory=lambda: [0.0, 0.2, -1.0])
    cone_angle_deg: float = 15.0
    tolerance: float = 1e-4
    tolerance_deg: float = 0.2
    representation: str = "exact"
    sweep_period: float = 8.0
    shaft_point: float = 0.05

    def check(self, fail, frame_names) -> None:
        if self.tip_frame not in frame_names:
            fail("task.tip_frame", f"no task frame '{self.tip_frame}'; valid: {frame_names}")
        vector(fail, "task.pivot", self.pivot)
        vector(fail, "task.direction", self.direction, nonzero=True)
        positive(fail, "task.cone_angle_deg", self.cone_angle_deg, upper=89.0)
        positive(fail, "task.tolerance", self.tolerance, upper=0.01)
        positive(fail, "task.tolerance_deg", self.tolerance_deg, upper=10.0)
        positive(fail, "task.sweep_period", self.sweep_period)
        positive(fail, "task.shaft_point", self.shaft_point, upper=1.0)


class VirtualRcm(Task):
    """VF1 on the tip at P_t and the γ-cone of VF4 on the tool axis around d̂."""

    config_type = VirtualRcmTask

    def __init__(self, config, context):
        super().__init__(config, context)
        self.tip = context.frame(config.tip_frame, field="task.tip_frame")
        pivot = np.asarray(config.pivot, dtype=float)
        if config.pivot_frame:
            try:
                pivot = context.pose(config.pivot_frame) @ pivot
            except Exception as e:
                raise ScenarioError(f"field 'task.pivot_frame': {e}") from None
        self.pivot_W = pivot
        self.direction_W = unit(config.direction, name="task.direction")
        self.angle = math.radians(config.cone_angle_deg)
        try:
            self._pivot = StayOnPoint(
                "pivot",
                self.tip,
                self.pivot_W,
                tolerance=config.tolerance,
                representation=config.representation,
            )
            self._cone = RotateAroundLine(
                "cone",
                self.tip,
                self.direction_W,
                angle=self.angle,
                tolerance=math.radians(config.tolerance_deg),
            )
        except FixtureError as e:
            raise ScenarioError(f"field 'task': {e}") from None

    def phases(self):
        return [Phase("virtual_rcm", [self._pivot, self._cone])]

    def command_frame(self):
        return self.tip

    def intent(self, t, kinematics, phase):
        # Sweep the shaft around d̂ about the tip: a rotation the cone leaves free.
        rate = 2.0 * math.pi / self.config.sweep_period
        return np.r_[rate * self.direction_W, 0.0, 0.0, 0.0]

    def metrics(self, log, kinematics):
        tips = [kinematics(self.tip, q) for q in log.q]
        pivot = np.array([np.linalg.norm(k.p_WF - self.pivot_W) for k in tips]) * 1e3
        angles = np.array([math.acos(np.clip(k.axis_W @ self.direction_W, -1, 1)) for k in tips])
        cone = np.degrees(np.abs(angles - self.angle))
        return {
            "pivot_error": Series(pivot, "mm"),
            "cone_angle_error": Series(cone, "deg"),
            "cone_revolutions": Series(
                np.array([sweep_revolutions([k.axis_W for k in tips], self.direction_W)]),
                "rev",
                per_tick=False,
            ),
        }

    def visuals(self):
        length = 0.06
        return [
            Visual("point", "pivot", self.pivot_W[None, :], size=0.0015, rgba=(1, 0.2, 0.2, 0.8)),
            Visual(
                "cone",
                "cone",
                self.pivot_W[None, :],
                direction=-self.direction_W,
                size=length,
                angle=self.angle,
                rgba=(0.2, 0.6, 1.0, 0.25),
            ),
        ]

    def plot(self, logs, kinematics, path):
        from vf_drake.plotting import plot_virtual_rcm

        plot_virtual_rcm(self, logs, kinematics, path)


def sweep_revolutions(axes, direction) -> float:
    """Net revolutions of the axes (unit vectors, in order) around ``direction``."""
    d = unit(direction)
    a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = a - d * (d @ a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    azimuth = np.unwrap([math.atan2(ax @ e2, ax @ e1) for ax in axes])
    return float(abs(azimuth[-1] - azimuth[0]) / (2.0 * math.pi)) if len(azimuth) else 0.0
