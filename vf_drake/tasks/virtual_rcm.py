"""Application 2 (§22.4.2): a virtual remote centre of motion — VF1 at the tip, VF4 as a cone.

The tool tip pivots on a point P_t other than any mechanical RCM while the surgeon sweeps the
shaft around a direction d̂_a at a fixed angle γ. The paper: d_a = [0, −0.2, 1], γ = 15°,
P_t = [0, 0, −10] mm from the mechanical RCM, tolerances 0.1 mm and 0.2°; measured with the
encoders over five trials, 0.01 ± 0.01 mm and 0.03 ± 0.02°.

How a run starts. With ``start: on_cone`` (the default) the initial configuration q0 must put
the tip on P_t and the tool axis on the cone, each within its ε, as in the paper's trials: the
metrics then measure the fixture holding the cone during the sweep, not a correction transient.
A scenario whose q0 is off the cone is refused, and the error gives the nearest configuration on
the cone (:func:`start_positions_on_cone`: Drake's InverseKinematics, nearest to q0 in joint
space) to paste into ``robot.initial_positions``. With ``start: as_given`` any q0 runs; the
fixtures then pull the tool onto the cone at their correction speed (0.01 m/s, 0.2 rad/s) and
that transient is part of the metrics.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform

from vf_drake.checks import MIN_PERIOD, positive, task_frame, vector
from vf_drake.errors import FixtureError, ScenarioError, format_choices
from vf_drake.fixtures import RotateAroundLine, StayOnPoint
from vf_drake.geometry import angle_between, perpendicular_basis, twist, unit
from vf_drake.kinematics import TaskFrame, joint_names
from vf_drake.problem import Phase
from vf_drake.tasks.base import Series, Task, Visual

#: How a virtual RCM run may start (see the module docstring).
START_CHOICES = ("on_cone", "as_given")


@dataclass
class VirtualRcmTask:
    """Settings of the virtual RCM task (SI unless the key says ``_deg``).

    Attributes:
        tip_frame: The task frame at the tool tip; its axis is the tool axis, pointing toward
            the tip.
        pivot: P_t in ``pivot_frame`` (m).
        pivot_frame: A frame of the scene, evaluated at q0; empty = world. Use a frame that
            does not move with the joints (``base``, a phantom's frame): the Steady Hand's
            ``rcm`` frame rides on its stage, so P_t = 10 mm below the mechanical RCM is given
            as (0, 0, 0.29) in ``base``.
        direction: The cone's axis d̂ for the tool axis, in world. The paper's
            d_a = [0, −0.2, 1] is for a shaft axis pointing away from the tip; with our tool
            axis (toward the tip) that cone is about [0, 0.2, −1].
        cone_angle_deg: γ (deg).
        tolerance: ε of the pivot (m).
        tolerance_deg: ε of the cone angle (deg).
        representation: ``exact`` or ``polyhedral`` for the pivot's sphere.
        sweep_period: The surgeon's time per revolution of the sweep (s).
        shaft_point: Distance from the tip up the shaft of the point drawn in the Fig. 22.8
            plot and traced in Meshcat (m).
        start: ``on_cone`` (q0 must be on the cone; see the module docstring) or ``as_given``.
    """

    tip_frame: str = "tool_tip"
    pivot: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.29])
    pivot_frame: str = "base"
    direction: list[float] = field(default_factory=lambda: [0.0, 0.2, -1.0])
    cone_angle_deg: float = 15.0
    tolerance: float = 1e-4
    tolerance_deg: float = 0.2
    representation: str = "exact"
    sweep_period: float = 8.0
    shaft_point: float = 0.05
    start: str = "on_cone"

    def check(self, fail, frame_names) -> None:
        task_frame(fail, "task.tip_frame", self.tip_frame, frame_names)
        vector(fail, "task.pivot", self.pivot)
        vector(fail, "task.direction", self.direction, nonzero=True)
        positive(fail, "task.cone_angle_deg", self.cone_angle_deg, upper=89.0)
        positive(fail, "task.tolerance", self.tolerance, upper=0.01)
        positive(fail, "task.tolerance_deg", self.tolerance_deg, upper=10.0)
        positive(fail, "task.sweep_period", self.sweep_period, least=MIN_PERIOD)
        positive(fail, "task.shaft_point", self.shaft_point, upper=1.0)
        if self.start not in START_CHOICES:
            fail("task.start", f"must be {format_choices(START_CHOICES)}; got {self.start!r}")


class VirtualRcm(Task):
    """VF1 on the tip at P_t and the γ-cone of VF4 on the tool axis around d̂."""

    config_type = VirtualRcmTask

    def __init__(self, config, context):
        super().__init__(config, context)
        self.tip = context.frame(config.tip_frame, field="task.tip_frame")
        self.pivot_W = scene_point(context, config.pivot, config.pivot_frame, "task.pivot_frame")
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
        self._rate = 2.0 * math.pi / config.sweep_period
        if config.start == "on_cone":
            self._check_start()

    def _check_start(self) -> None:
        """Refuses a q0 off the cone, naming the nearest configuration on it."""
        c = self.config
        k0 = self.context.kinematics(self.tip)
        pivot_off = float(np.linalg.norm(k0.p_WF - self.pivot_W))
        cone_off = abs(angle_between(k0.axis_W, self.direction_W) - self.angle)
        if pivot_off <= c.tolerance and cone_off <= math.radians(c.tolerance_deg):
            return
        plant = self.context.plant
        q = start_positions_on_cone(
            plant, self.context.q0, self.tip, self.pivot_W, self.direction_W, self.angle
        )
        fix = (
            f"set it to {format_positions(plant, q)} (the nearest configuration on the cone)"
            if q is not None
            else "no configuration within the joint limits puts the tip there"
        )
        raise ScenarioError(
            "field 'robot.initial_positions': the tool does not start on the virtual RCM "
            f"(tip {pivot_off * 1e3:.3f} mm from P_t, axis {math.degrees(cone_off):.3f}° off "
            f"the {c.cone_angle_deg:g}° cone); {fix}, or set task.start: as_given"
        )

    def phases(self):
        return [Phase("virtual_rcm", [self._pivot, self._cone])]

    def command_frame(self):
        return self.tip

    def trace_frame(self):
        return shaft_frame(self.tip, self.config.shaft_point)

    def intent(self, t, kinematics, phase):
        # Sweep the shaft around d̂ about the tip, without rolling the tool: ω = Ω (d̂ − (d̂·l̂) l̂)
        # turns l̂ like Ω d̂ does (ω × l̂ = Ω d̂ × l̂) but has no part along l̂, so a roll joint
        # never runs into its limit however many turns the surgeon makes.
        axis = kinematics[self.tip.name].axis_W
        d = self.direction_W
        omega = self._rate * (d - float(d @ axis) * axis)
        return twist(omega, 0.0)

    def metrics(self, log, kinematics):
        tips = [kinematics(self.tip, q) for q in log.q]
        pivot = np.array([np.linalg.norm(k.p_WF - self.pivot_W) for k in tips]) * 1e3
        angles = np.array([angle_between(k.axis_W, self.direction_W) for k in tips])
        cone = np.degrees(np.abs(angles - self.angle))
        return {
            "pivot_error": Series(pivot, "mm"),
            "cone_angle_error": Series(cone, "deg"),
            "cone_revolutions": Series(
                np.array([sweep_revolutions([k.axis_W for k in tips], self.direction_W)]),
                "rev",
                per_tick=False,
                group="values",
            ),
        }

    def desired_circle(self):
        """The circle the shaft point should follow: (centre (m), normal d̂, radius (m))."""
        offset = self.config.shaft_point
        center = self.pivot_W - offset * math.cos(self.angle) * self.direction_W
        return center, self.direction_W, offset * math.sin(self.angle)

    def visuals(self):
        length = 0.06
        center, normal, radius = self.desired_circle()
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
            Visual(
                "circle",
                "shaft_circle",
                center[None, :],
                direction=normal,
                size=radius,
                rgba=(0.1, 0.1, 0.1, 0.9),
            ),
        ]

    def plot(self, logs, kinematics, path):
        from vf_drake.plotting import plot_virtual_rcm

        plot_virtual_rcm(self, logs, kinematics, path)


def scene_point(context, point, frame_name: str, field_name: str) -> np.ndarray:
    """A point (m) given in a scene frame at q0 (in world if ``frame_name`` is empty), in world."""
    p = np.asarray(point, dtype=float)
    if not frame_name:
        return p
    try:
        return context.pose(frame_name) @ p
    except Exception as e:  # ModelError from the frame lookup, with the valid names
        raise ScenarioError(f"field '{field_name}': {e}") from None


def shaft_frame(tip: TaskFrame, offset: float) -> TaskFrame:
    """A task frame ``offset`` (m) up the shaft from ``tip`` (against its axis), same axis."""
    p_F = -offset * np.asarray(tip.axis_F)
    X_PS = tip.X_PF @ RigidTransform(p_F)
    return TaskFrame(
        f"{tip.name}_shaft_point", tip.parent_frame, X_PS, tip.axis_F, tip.model_instance
    )


def sweep_revolutions(axes, direction) -> float:
    """Net revolutions of the axes (unit vectors, in order) around ``direction``."""
    d = unit(direction)
    B = perpendicular_basis(d)
    azimuth = np.unwrap([math.atan2(ax @ B[:, 1], ax @ B[:, 0]) for ax in axes])
    return float(abs(azimuth[-1] - azimuth[0]) / (2.0 * math.pi)) if len(azimuth) else 0.0


def start_positions_on_cone(plant, q_seed, frame: TaskFrame, point_W, direction_W, angle):
    """The joint positions nearest ``q_seed`` that put ``frame`` on ``point_W`` at ``angle`` to d̂.

    Solves, with Drake's InverseKinematics within the joint limits, min ‖q − q_seed‖² subject to
    p_WF(q) = point_W and ∠(l̂(q), d̂) = angle. With angle = 0 the axis lies along d̂ (a tool
    entering a port along a direction).

    Args:
        plant: A finalized plant with the frame's parent.
        q_seed: The configuration to stay near (rad or m), shape (n,).
        frame: The task frame (its origin and axis l̂).
        point_W: Where its origin must be (m, world), shape (3,).
        direction_W: d̂ (world, unit), shape (3,).
        angle: γ (rad), in [0, π].

    Returns:
        q, shape (n,), or None if no configuration within the limits satisfies both (to 1e-6).
    """
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    from vf_drake.kinematics import _find_frame

    parent = _find_frame(plant, frame.parent_frame, frame.model_instance)
    p_PF = frame.X_PF.translation()
    axis_P = frame.X_PF.rotation().matrix() @ np.asarray(frame.axis_F)
    point_W = np.asarray(point_W, dtype=float)
    q_seed = np.asarray(q_seed, dtype=float)
    ik = InverseKinematics(plant, with_joint_limits=True)
    d = unit(direction_W, name="direction_W")
    ik.AddPositionConstraint(parent, p_PF, plant.world_frame(), point_W, point_W)
    if angle > 1e-6:
        ik.AddAngleBetweenVectorsConstraint(parent, axis_P, plant.world_frame(), d, angle, angle)
    else:  # the angle's gradient vanishes at 0: pin a second point of the axis instead
        back = point_W - 0.1 * d
        ik.AddPositionConstraint(parent, p_PF - 0.1 * axis_P, plant.world_frame(), back, back)
    q = ik.q()
    prog = ik.get_mutable_prog()
    prog.AddQuadraticErrorCost(np.eye(len(q)), q_seed, q)
    prog.SetInitialGuess(q, q_seed)
    result = Solve(prog)
    if not result.is_success():
        return None
    solution = result.GetSolution(q)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, solution)
    X_WF = parent.CalcPoseInWorld(context) @ frame.X_PF
    axis_W = X_WF.rotation().matrix() @ np.asarray(frame.axis_F)
    miss = np.linalg.norm(X_WF.translation() - point_W)
    if miss > 1e-6 or abs(angle_between(axis_W, d) - angle) > 1e-6:
        return None
    return solution


def format_positions(plant, q) -> str:
    """``q`` as a YAML flow mapping of joint name → position, e.g. ``{stage_x: 0.0, ...}``."""
    return "{" + ", ".join(f"{n}: {v:.9g}" for n, v in zip(joint_names(plant), q)) + "}"
