"""The laparoscopic trocar: the shaft passes through a port while the surgeon steers the tip.

The virtual RCM of §22.4.2 in the form laparoscopy uses it. The tool enters the body through a
port P (the skin block's ``port`` frame); the tool's axis must keep passing through P within ε
(:class:`~vf_drake.fixtures.PassThroughPoint`: a point-to-line bound on the shaft), while the tip
moves freely inside the body: the surgeon steers it (a
:class:`~vf_drake.fixtures.FollowInput` on the tip's translation), and the robot pivots and
slides the shaft about P to follow.

The surgeon's intent is to trace a figure-eight with the tip around its start, in the plane
⊥ the entry direction, going ``depth_amplitude`` deeper and back in each loop; the hand aims at
the moving target point with a proportional correction, v = ṗ_target + k (p_target − p_tip).

How a run starts. With ``start: on_port`` (the default) q0 must have the port on the tool axis
within ε, between the tip and the end of the shaft; otherwise the scenario is refused with the
configuration nearest q0 that enters the port along ``entry_direction`` with the tip
``entry_depth`` past it. ``start: as_given`` accepts any q0 (the fixture then pulls the axis onto
the port, and that transient is part of the metrics).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from vf_drake.checks import MIN_PERIOD, non_negative, positive, task_frame, vector
from vf_drake.errors import FixtureError, ScenarioError, format_choices
from vf_drake.fixtures import FollowInput, PassThroughPoint
from vf_drake.geometry import perpendicular_basis, twist, unit
from vf_drake.problem import Phase
from vf_drake.tasks.base import Series, Task, Visual
from vf_drake.tasks.virtual_rcm import format_positions, scene_point, start_positions_on_cone

#: How a trocar run may start (see the module docstring).
START_CHOICES = ("on_port", "as_given")


@dataclass
class TrocarTask:
    """Settings of the trocar task (SI units).

    Attributes:
        tip_frame: The task frame at the tool tip; its axis is the tool axis, toward the tip.
        port: The port P in ``port_frame`` (m).
        port_frame: A frame of the scene, evaluated at q0 (default: the skin block's ``port``);
            empty = world.
        tolerance: ε, how far P may be from the tool axis (m).
        representation: ``exact`` (the Lorentz cone) or ``polyhedral`` (the 8-gon).
        path_radius: Half the width of the tip's figure-eight (m).
        path_period: The surgeon's time per loop of the figure-eight (s).
        depth_amplitude: How much deeper the tip goes, and back, in each loop (m).
        steer_gain: k, how fast the surgeon's hand corrects toward the intended point (1/s).
        shaft_length: The length of shaft past which the port must stay, from the tip (m): the
            straight tool's shaft is 0.09 m.
        entry_direction: The tool axis of the suggested start (world, toward the tip).
        entry_depth: How far past the port the tip is at the suggested start (m).
        start: ``on_port`` (q0 must pass through the port) or ``as_given``.
    """

    tip_frame: str = "tool_tip"
    port: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    port_frame: str = "port"
    tolerance: float = 1e-4
    representation: str = "exact"
    path_radius: float = 0.008
    path_period: float = 5.0
    depth_amplitude: float = 0.005
    steer_gain: float = 4.0
    shaft_length: float = 0.09
    entry_direction: list[float] = field(default_factory=lambda: [0.0, 0.0, -1.0])
    entry_depth: float = 0.04
    start: str = "on_port"

    def check(self, fail, frame_names) -> None:
        task_frame(fail, "task.tip_frame", self.tip_frame, frame_names)
        vector(fail, "task.port", self.port)
        positive(fail, "task.tolerance", self.tolerance, upper=0.01)
        positive(fail, "task.path_radius", self.path_radius, upper=0.1)
        positive(fail, "task.path_period", self.path_period, least=MIN_PERIOD)
        non_negative(fail, "task.depth_amplitude", self.depth_amplitude, upper=0.1)
        positive(fail, "task.steer_gain", self.steer_gain, upper=1000.0)
        positive(fail, "task.shaft_length", self.shaft_length, upper=1.0)
        vector(fail, "task.entry_direction", self.entry_direction, nonzero=True)
        positive(fail, "task.entry_depth", self.entry_depth, upper=self.shaft_length)
        if self.start not in START_CHOICES:
            fail("task.start", f"must be {format_choices(START_CHOICES)}; got {self.start!r}")


class Trocar(Task):
    """The port P stays on the tool axis (within ε) while the surgeon steers the tip."""

    config_type = TrocarTask

    def __init__(self, config, context):
        super().__init__(config, context)
        self.tip = context.frame(config.tip_frame, field="task.tip_frame")
        self.port_W = scene_point(context, config.port, config.port_frame, "task.port_frame")
        try:
            self._port = PassThroughPoint(
                "port",
                self.tip,
                self.port_W,
                tolerance=config.tolerance,
                representation=config.representation,
            )
            self._steer = FollowInput("steer", self.tip, components="translation")
        except FixtureError as e:
            raise ScenarioError(f"field 'task': {e}") from None
        if config.start == "on_port":
            self._check_start()
        k0 = context.kinematics(self.tip)
        self.start_W = k0.p_WF.copy()
        self.entry_axis_W = k0.axis_W.copy()
        self._basis = perpendicular_basis(self.entry_axis_W)
        self._rate = 2.0 * math.pi / config.path_period

    def _check_start(self) -> None:
        """Refuses a q0 whose axis misses the port, naming a configuration that enters it."""
        c = self.config
        k0 = self.context.kinematics(self.tip)
        off = self._port.error(k0)
        depth = -self._port.axis_offset(k0)
        if off <= c.tolerance and 0.0 < depth < c.shaft_length:
            return
        plant = self.context.plant
        entry = unit(c.entry_direction, name="task.entry_direction")
        q = start_positions_on_cone(
            plant, self.context.q0, self.tip, self.port_W + c.entry_depth * entry, entry, 0.0
        )
        fix = (
            f"set it to {format_positions(plant, q)} (the nearest configuration entering the "
            f"port along task.entry_direction, {c.entry_depth * 1e3:g} mm deep)"
            if q is not None
            else "no configuration within the joint limits enters the port so"
        )
        raise ScenarioError(
            "field 'robot.initial_positions': the tool does not start through the port "
            f"(the port is {off * 1e3:.3f} mm from the tool axis, the tip {depth * 1e3:.1f} mm "
            f"past it; the shaft is {c.shaft_length * 1e3:g} mm); {fix}, or set task.start: "
            "as_given"
        )

    def phases(self):
        return [Phase("trocar", [self._port, self._steer])]

    def command_frame(self):
        return self.tip

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The surgeon's intended tip point (m) and its velocity (m/s) at time t (s), world.

        A figure-eight (lemniscate of Gerono) through the start, x = r sin θ, y = (r/2) sin 2θ
        in the plane ⊥ the entry axis, and a depth a (1 − cos θ)/2 along it, with θ = 2π t / T.
        """
        c = self.config
        w = self._rate
        theta = w * t
        r, a = c.path_radius, c.depth_amplitude
        e1, e2 = self._basis[:, 0], self._basis[:, 1]
        lateral = r * math.sin(theta) * e1 + 0.5 * r * math.sin(2 * theta) * e2
        depth = 0.5 * a * (1.0 - math.cos(theta))
        point = self.start_W + lateral + depth * self.entry_axis_W
        velocity = (
            r * w * math.cos(theta) * e1
            + r * w * math.cos(2 * theta) * e2
            + 0.5 * a * w * math.sin(theta) * self.entry_axis_W
        )
        return point, velocity

    def intent(self, t, kinematics, phase):
        point, velocity = self.target(t)
        tip = kinematics[self.tip.name].p_WF
        return twist(0.0, velocity + self.config.steer_gain * (point - tip))

    def metrics(self, log, kinematics):
        tips = [kinematics(self.tip, q) for q in log.q]
        p = np.array([k.p_WF for k in tips])
        port = np.array([self._port.error(k) for k in tips]) * 1e3
        depth = np.array([-self._port.axis_offset(k) for k in tips]) * 1e3
        intended = np.array([self.target(t)[0] for t in log.t])
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1) if len(p) > 1 else np.zeros(1)
        return {
            "port_error": Series(port, "mm"),
            "tip_path_error": Series(np.linalg.norm(p - intended, axis=1) * 1e3, "mm"),
            "tip_path_length": Series(
                np.array([steps.sum() * 1e3]), "mm", per_tick=False, group="values"
            ),
            "tip_excursion": Series(
                np.array([np.max(np.linalg.norm(p - p[0], axis=1)) * 1e3]),
                "mm",
                per_tick=False,
                group="values",
            ),
            "insertion_depth": Series(depth, "mm", group="values"),
        }

    def visuals(self):
        times = np.linspace(0.0, self.config.path_period, 200)
        path = np.array([self.target(t)[0] for t in times])
        entry_top = self.port_W - 0.05 * self.entry_axis_W
        return [
            Visual("point", "port", self.port_W[None, :], size=0.0015, rgba=(1, 0.2, 0.2, 0.8)),
            Visual("polyline", "tip_path", path, rgba=(0.1, 0.6, 1.0, 0.8)),
            Visual(
                "line",
                "entry_axis",
                np.vstack((entry_top, self.start_W)),
                rgba=(0.5, 0.5, 0.5, 0.6),
            ),
        ]

    def plot(self, logs, kinematics, path):
        plot_trocar(self, logs, kinematics, path)


def plot_trocar(task: Trocar, logs, kinematics, path) -> None:
    """The tip's path and the shaft pivoting on the port (3-D), and the error profiles.

    Left: trial 0's tip path against the intended figure-eight, with the tool axis drawn at a
    few instants, all through the port (mm, relative to the port). Right: the port error and
    the tip's distance from the intended path against time, every trial, ε dashed.
    """
    import matplotlib.pyplot as plt

    from vf_drake.plotting import save

    log = logs[0]
    tips = [kinematics(task.tip, q) for q in log.q]
    p = (np.array([k.p_WF for k in tips]) - task.port_W) * 1e3
    intended = (np.array([task.target(t)[0] for t in log.t]) - task.port_W) * 1e3
    fig = plt.figure(figsize=(12, 5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax3.plot(*intended.T, "k:", lw=1.0, label="intended tip path")
    ax3.plot(*p.T, lw=1.0, label="tip (robot)")
    for i in np.linspace(0, len(tips) - 1, 12).astype(int):
        # The shaft from the tip to 15 mm above the port.
        length = -task._port.axis_offset(tips[i]) * 1e3 + 15.0
        ax3.plot(*np.vstack((p[i], p[i] - length * tips[i].axis_W)).T, color="0.6", lw=0.8)
    ax3.scatter([0], [0], [0], color="r", s=20, label="port")
    ax3.set_box_aspect((1.0, 1.0, 1.4))  # not to scale: the shaft is 5× longer than the path
    ax3.locator_params(nbins=5)
    ax3.set_xlabel("x (mm)")
    ax3.set_ylabel("y (mm)")
    ax3.set_zlabel("z (mm)")
    ax3.set_title("tip path; the shaft pivots on the port")
    ax3.legend(loc="upper left", fontsize=8)
    top = fig.add_subplot(2, 2, 2)
    bottom = fig.add_subplot(2, 2, 4, sharex=top)
    for k, trial in enumerate(logs):
        m = task.metrics(trial, kinematics)
        top.plot(trial.t, m["port_error"].values, lw=0.7, label=f"trial {k}")
        bottom.plot(trial.t, m["tip_path_error"].values, lw=0.7)
    top.axhline(task.config.tolerance * 1e3, color="k", ls="--", lw=0.8, label="ε")
    top.set_ylabel("port error (mm)")
    top.legend(loc="upper right", fontsize=7, ncol=3)
    bottom.set_ylabel("tip from intended (mm)")
    bottom.set_xlabel("time (s)")
    top.set_title("error profiles")
    save(fig, path)
