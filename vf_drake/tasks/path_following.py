"""Application 1 (§22.4.1): path following along a b-spline, with the tool kept perpendicular.

Femur cutting, modelled as in the paper: the tool tip (task frame {t}) follows C₁, a
5th-degree b-spline interpolating points digitised on connected line segments drawn in the
plane Π of a plate, while a point on the shaft (task frame {s}) follows C₂, C₁ translated
along Π's normal by the tip-to-shaft distance — so the tool stays perpendicular to Π. Each
tick, x_p,t^cl is the point of C₁ closest to the tip and x_p,s^cl its projection on C₂; VF3
holds each frame within ε₃ of the tangent line at its point. The two VF3 hold the tool
perpendicular across the path only: along the tangent the shaft point is free, so the tool may
tilt forward, and at a turn that tilt becomes an error across the new tangent (on the kinematic
plant at 50 mm/s with no speed cap, the shaft 0.28 mm beyond ε₃). So by default a VF2 also holds
the tool axis along −n̂ within the tilt the two VF3 allow across the path,
atan(2ε₃ / shaft_offset); ``upright: false`` drops it (the paper's two VF3). A speed cap,
:class:`~vf_drake.fixtures.SlowAtTurns`, slows the tip at the turns for a servo that lags,
and stops it at C₁'s end. Once the tip has come along C₁ to within ``end_threshold`` of its
end (measured along C₁ from the tracked closest point: a path that passes near its own end is
not done there), a second phase holds the tool there, perpendicular (VF1 on both frames), so
that the hand's drift does not carry it past the end along the last tangent. The tip must
start at C₁'s start.

The paper measured a tip error of 0.32 ± 0.19 mm (five trials, Optotrak, ~150 ms loop),
largest at the sharp turns, and smaller turn errors with shorter loops (Fig. 22.6: 150 ms
against 40 ms).
"""

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from vf_drake.checks import positive, task_frame, vector
from vf_drake.curves import (
    CurveLine,
    PathCurve,
    ShiftedCurveLine,
    departure_from_polyline,
    polyline_samples,
    turn_angles,
)
from vf_drake.errors import FixtureError, ModelError, ScenarioError
from vf_drake.fixtures import MaintainDirection, MoveAlongLine, SlowAtTurns, StayOnPoint
from vf_drake.fixtures.base import DEFAULT_CAPTURE
from vf_drake.fixtures.slow_at_turns import MIN_ACCELERATION
from vf_drake.geometry import twist
from vf_drake.problem import Goal, Phase
from vf_drake.tasks.base import Series, Task, Visual
from vf_drake.tasks.path_push import (
    CheckPathSettings,
    CheckStartOnPath,
    PushVelocity,
    RemainingPath,
)

_log = logging.getLogger("vf_drake")

#: How far (m) C₁ may depart from the typed segments before a run is warned of it: the default
#: path's corners take it 0.18 mm out; 0.1 m samples of degree 3 had taken it 2.8 mm out.
DEPARTURE_WARNING = 5e-4


def _default_vertices() -> list[list[float]]:
    # Five segments with 90° and 135° turns, 66 mm long, starting at the surface frame's origin.
    return [
        [0.0, 0.0],
        [0.016, 0.0],
        [0.016, 0.012],
        [0.004, 0.012],
        [0.013, 0.021],
        [0.0, 0.021],
    ]


@dataclass
class PathFollowingTask:
    """Settings of the path-following task (SI units).

    Attributes:
        tip_frame: The task frame at the tool tip; its axis is the tool axis, toward the tip.
        shaft_frame: The task frame at a point on the shaft, above the tip.
        plane_frame: A frame of the scene whose x-y plane is Π and whose z is Π's normal,
            pointing to the side the tool comes from (e.g. a phantom's ``surface``).
        vertices: The line segments' end points [x, y] in ``plane_frame`` (m), in order;
            the first should be where the tip starts.
        sample_spacing: The distance between the digitised samples on the segments (m).
        degree: The b-spline's degree (5 in the paper).
        shaft_offset: The distance from C₁ to C₂ along the normal (m): the tip-to-shaft
            distance of the two task frames (checked against the tool at q0).
        tolerance: ε₃ of both VF3 fixtures (m).
        representation: ``exact`` or ``polyhedral`` (the paper's 8-gon) for the VF3 bounds.
        push_speed: The surgeon's intended speed along the path's tangent (m/s).
        stop_distance: The surgeon slows down linearly over this last stretch of the path (m).
        end_threshold: The path is done when the tip's closest point on C₁ (tracked from
            tick to tick) is this close to C₁'s end, along C₁ (m); then the tip is held at
            the end.
        turn_window: Ticks whose closest point lies within this arc length of a turn count
            as "at the turn" for ``turn_path_error`` (m).
        upright: Also hold the tool axis along −n̂ (VF2, ``tool_upright``) within
            :attr:`PathFollowing.tilt_tolerance` (rad), so that the tool cannot tilt along the
            path either; false: no VF2 (the paper's two VF3, and the speed cap on the shaft
            point as well as on the tip, so that the shaft does not run ahead of a capped
            tip).
        turn_acceleration: Cap the tip's speed along C₁ so that it turns and brakes with at
            most this acceleration (m/s², :class:`~vf_drake.fixtures.SlowAtTurns`,
            ``slow_at_turns``), for a servo that lags a turning set-point; ``.inf``: no cap.
            The default 1 m/s² allows 10 mm/s at C₁'s sharpest turns (0.1 mm radius), above
            the default push.
    """

    tip_frame: str = "tool_tip"
    shaft_frame: str = "tool_shaft"
    plane_frame: str = "surface"
    vertices: list[list[float]] = field(default_factory=_default_vertices)
    sample_spacing: float = 0.002
    degree: int = 5
    shaft_offset: float = 0.05
    tolerance: float = 1e-4
    representation: str = "exact"
    push_speed: float = 0.005
    stop_distance: float = 0.002
    end_threshold: float = 5e-4
    turn_window: float = 0.003
    upright: bool = True
    turn_acceleration: float = 1.0

    def check(self, fail, frame_names) -> None:
        for name in ("tip_frame", "shaft_frame"):
            value = getattr(self, name)
            task_frame(fail, f"task.{name}", value, frame_names)
        if self.tip_frame == self.shaft_frame:
            fail("task.shaft_frame", "must differ from task.tip_frame")
        if not self.plane_frame:
            fail("task.plane_frame", "a frame of the scene is needed, e.g. 'surface'")
        if len(self.vertices) < 2:
            fail("task.vertices", f"needs at least 2 points; got {len(self.vertices)}")
        for i, v in enumerate(self.vertices):
            vector(fail, f"task.vertices[{i}]", v, size=2)  # [x, y] (m)
        positive(fail, "task.sample_spacing", self.sample_spacing, upper=0.1)
        positive(fail, "task.shaft_offset", self.shaft_offset, upper=1.0)
        CheckPathSettings(fail, self)
        positive(fail, "task.turn_window", self.turn_window, upper=0.1)
        a, least = self.turn_acceleration, MIN_ACCELERATION
        if a != math.inf and (
            isinstance(a, bool) or not (isinstance(a, (int, float)) and least <= a <= 1e3)
        ):
            fail(
                "task.turn_acceleration",
                f"must be in [{least:g}, 1000] m/s², or .inf: no cap; got {a}",
            )


class PathFollowing(Task):
    """VF3 on the tip along C₁ and VF3 on a shaft point along C₂ = C₁ + shaft_offset · n̂,
    and (``upright``) VF2 on the tool axis along −n̂.

    Phases: ``follow_path`` (the two VF3, the VF2 if ``upright``, and the speed caps unless
    ``turn_acceleration`` is .inf), until the tip is within ``end_threshold`` of C₁'s end;
    then ``hold_at_end`` (VF1 on the tip at the end and on the shaft point above it).
    """

    config_type = PathFollowingTask

    def __init__(self, config, context):
        super().__init__(config, context)
        self.tip = context.frame(config.tip_frame, field="task.tip_frame")
        self.shaft = context.frame(config.shaft_frame, field="task.shaft_frame")
        try:
            self.X_WP = context.pose(config.plane_frame)
        except ModelError as e:
            raise ScenarioError(f"field 'task.plane_frame': {e}") from None
        self.normal_W = self.X_WP.rotation().matrix()[:, 2].copy()
        try:
            samples_P, self.vertex_indices = polyline_samples(
                config.vertices, config.sample_spacing
            )
            if len(samples_P) < config.degree + 1:  # a short path, cut into too few samples
                raise ScenarioError(
                    f"field 'task.vertices': the path is cut into {len(samples_P)} samples, "
                    f"{config.sample_spacing:g} m apart, and a degree-{config.degree} b-spline "
                    f"needs at least {config.degree + 1}; lower task.sample_spacing or "
                    "task.degree"
                )
            self.curve = PathCurve((self.X_WP @ samples_P.T).T, degree=config.degree)
        except FixtureError as e:
            raise ScenarioError(f"field 'task.vertices': {e}") from None
        self.vertices_W = self.curve.samples_W[self.vertex_indices]
        self._WarnIfFarFromVertices()
        #: Arc length (m) and turn angle (rad) of each interior vertex.
        self.turn_arcs = self.curve.arc_length(
            self.curve.sample_parameters[self.vertex_indices[1:-1]]
        )
        self.turn_angles = turn_angles(self.vertices_W)
        #: The tilt (rad) the two VF3 allow across the path, each frame ε₃ off its line.
        self.tilt_tolerance = math.atan(2.0 * config.tolerance / config.shaft_offset)
        self._check_start(context)

        self.tip_line = CurveLine(self.curve)
        self.shaft_line = ShiftedCurveLine(self.tip_line, config.shaft_offset * self.normal_W)
        self._intent_line = CurveLine(self.curve)
        options = {"tolerance": config.tolerance, "representation": config.representation}
        self.end_W = self.curve.point(self.curve.end)
        # Listed before the shaft's: the shaft's line reads the tip's closest point of the tick.
        self._tip_on_c1 = MoveAlongLine("tip_on_c1", self.tip, self.tip_line, **options)
        self._shaft_on_c2 = MoveAlongLine("shaft_on_c2", self.shaft, self.shaft_line, **options)
        self._upright = MaintainDirection(
            "tool_upright",
            self.tip,
            -self.normal_W,
            tolerance=self.tilt_tolerance,
            representation=config.representation,
        )
        # The speed caps: the tip's, and without the VF2 the shaft point's too (along the same
        # tangent), or the shaft would run ahead of a capped tip and tilt the tool forward.
        self._slow_at_turns = []
        if config.turn_acceleration != math.inf:
            frames = [self.tip] if config.upright else [self.tip, self.shaft]
            self._slow_at_turns = [
                SlowAtTurns(
                    "slow_at_turns" if frame is self.tip else "shaft_slow_at_turns",
                    frame,
                    self.tip_line,
                    acceleration=config.turn_acceleration,
                )
                for frame in frames
            ]
        self._tip_at_end = StayOnPoint("tip_at_end", self.tip, self.end_W, **options)
        self._remaining = RemainingPath("tip_to_end", self.tip, self.tip_line)
        # Held, the tool must not tilt either: with the tip pinned the hand's drift would.
        self._shaft_at_end = StayOnPoint(
            "shaft_at_end", self.shaft, self.end_W + self.shaft_line.offset_W, **options
        )

    def _WarnIfFarFromVertices(self) -> None:
        """Logs a warning when C₁ departs from the typed segments by more than
        :data:`DEPARTURE_WARNING`: the tip follows C₁ within microns, so its errors read small
        while it traces a shape other than the one drawn."""
        distance, p_W = departure_from_polyline(self.curve, self.vertices_W)
        if distance > DEPARTURE_WARNING:
            where = np.round(self.plane_coordinates(p_W)[0] * 1e3, 2).tolist()
            _log.warning(
                "field 'task.vertices': C1, the b-spline through the samples, departs from the "
                "typed segments by up to %.3g mm (at %s mm in the plane frame); a smaller "
                "task.sample_spacing (now %g m) or a lower task.degree keeps it closer",
                distance * 1e3,
                where,
                self.config.sample_spacing,
            )

    def _check_start(self, context) -> None:
        tip = context.kinematics(self.tip).p_WF
        shaft = context.kinematics(self.shaft).p_WF
        apart = float(np.linalg.norm(shaft - tip))
        # C₂ is C₁ raised by shaft_offset: a shaft point off by more than ε₃ starts (and stays)
        # beyond its VF3's tolerance.
        if abs(apart - self.config.shaft_offset) > self.config.tolerance:
            raise ScenarioError(
                f"field 'task.shaft_offset': {self.config.shaft_offset:g} m, but the task frames "
                f"'{self.tip.name}' and '{self.shaft.name}' are {apart:.6g} m apart (more than "
                f"task.tolerance, {self.config.tolerance:g} m, off)"
            )
        CheckStartOnPath(
            self.curve, tip, field="task.vertices", fix="the phantom or the vertices", digits=4
        )
        if self.config.upright:
            axis = context.kinematics(self.tip).axis_W
            tilt = math.degrees(math.acos(min(max(float(-axis @ self.normal_W), -1.0), 1.0)))
            if tilt > math.degrees(DEFAULT_CAPTURE["rotation"]):
                raise ScenarioError(
                    f"field 'task.upright': the tool tip frame '{self.tip.name}''s axis starts "
                    f"{tilt:.3g}° from the plate's inward normal, which the task holds it along "
                    f"(within {math.degrees(self.tilt_tolerance):.2g}°); point the frame's axis "
                    "along the tool, toward the tip, or set task.upright: false"
                )

    # ------------------------------------------------------------------ control

    def phases(self):
        upright = [self._upright] if self.config.upright else []
        return [
            Phase(
                "follow_path",
                # The speed caps read the tip's closest point of the tick: after tip_on_c1.
                [self._tip_on_c1, self._shaft_on_c2, *upright, *self._slow_at_turns],
                goals=[Goal(self._remaining, self.config.end_threshold)],
            ),
            Phase("hold_at_end", [self._tip_at_end, self._shaft_at_end]),
        ]

    def command_frame(self):
        return self.tip

    def Reset(self):
        """Forgets the surgeon's closest point on the path: a new run starts at its start."""
        self._intent_line.reset()

    def intent(self, t, kinematics, phase):
        # Push along the tangent at the tip's closest point, easing off before the end.
        if phase != 0:
            return np.zeros(6)
        c = self.config
        p_WT = kinematics[self.tip.name].p_WF
        return twist(
            0.0, PushVelocity(self._intent_line, self.curve, p_WT, c.push_speed, c.stop_distance)
        )

    # ------------------------------------------------------------------ scoring

    def evaluate(self, log, kinematics) -> dict:
        """Per-tick geometry of a trial, from the logged joint positions (encoders).

        Returns a dict of arrays (SI): ``p_tip`` (k, 3), ``tip_error`` (k,) distance to C₁,
        ``arc`` (k,) arc length of the tip's closest point, ``tilt`` (k,) angle of the tool
        axis from −n̂ (rad), ``lag`` (k,) distance of the tip at the logged command (the last
        one sent, which the robot should have reached) from the tip at the measured q.
        """
        tips = [kinematics(self.tip, q) for q in log.q]
        p = np.array([k.p_WF for k in tips]).reshape(-1, 3)
        axes = np.array([k.axis_W for k in tips]).reshape(-1, 3)
        p_cmd = np.array([kinematics(self.tip, q).p_WF for q in log.q_cmd]).reshape(-1, 3)
        u = self.curve.tracked_parameters(p)  # as the tick tracks it: no jump between legs
        tip_error = np.linalg.norm(self.curve.points(u) - p, axis=1)
        cosine = np.clip(axes @ -self.normal_W, -1.0, 1.0)
        sine = np.linalg.norm(np.cross(axes, -self.normal_W), axis=1)
        return {
            "p_tip": p,
            "tip_error": tip_error,
            "arc": np.asarray(self.curve.arc_length(u)),
            "tilt": np.arctan2(sine, cosine),
            "lag": np.linalg.norm(p_cmd - p, axis=1),
        }

    def error_profile(self, log, kinematics) -> tuple[np.ndarray, np.ndarray]:
        """(arc length, tip error) of the ``follow_path`` ticks of a trial (m, m), shape (k,)."""
        e = self.evaluate(log, kinematics)
        following = np.asarray(log.phase) == 0
        return e["arc"][following], e["tip_error"][following]

    def near_turns(self, arc) -> np.ndarray:
        """True for the arc lengths (m) within ``turn_window`` of a turn, shape like ``arc``."""
        arc = np.asarray(arc, dtype=float)
        if not len(self.turn_arcs):
            return np.zeros(arc.shape, dtype=bool)
        gap = np.min(np.abs(arc[..., None] - self.turn_arcs), axis=-1)
        return gap <= self.config.turn_window

    def metrics(self, log, kinematics):
        """The path-following metrics of one trial.

        Errors are over the ticks of the ``follow_path`` phase: ``tip_path_error`` (mm, the
        tip's distance to C₁), ``turn_path_error`` (mm, the same within ``turn_window`` of a
        turn), ``tool_perpendicular_error`` (deg, the tool axis against Π's normal),
        ``tracking_lag`` (mm, the tip at the last commanded q against the tip at the measured
        q: 0 for a kinematic robot).
        ``path_progress`` (a value, per trial): the fraction of C₁'s arc length the tip
        reached, over the whole trial.
        """
        e = self.evaluate(log, kinematics)
        progress = float(np.max(e["arc"]) / self.curve.length) if len(e["arc"]) else 0.0
        following = np.asarray(log.phase) == 0
        error = e["tip_error"][following]
        turns = self.near_turns(e["arc"][following])
        return {
            "tip_path_error": Series(error * 1e3, "mm"),
            "turn_path_error": Series(error[turns] * 1e3, "mm"),
            "tool_perpendicular_error": Series(np.degrees(e["tilt"][following]), "deg"),
            "tracking_lag": Series(e["lag"][following] * 1e3, "mm"),
            "path_progress": Series(np.array([progress]), "fraction", False, "values"),
        }

    # ------------------------------------------------------------------ drawing

    def visuals(self):
        c1 = self.curve.polyline()
        offset = self.config.shaft_offset * self.normal_W
        return [
            Visual(
                "plane",
                "plane",
                self.X_WP.translation()[None, :],
                direction=self.normal_W,
                size=0.04,
                rgba=(0.9, 0.9, 0.6, 0.25),
            ),
            # Lifted 0.1 mm so the plate does not hide C₁.
            Visual("polyline", "c1", c1 + 1e-4 * self.normal_W, rgba=(0.1, 0.4, 1.0, 1.0)),
            Visual("polyline", "c2", c1 + offset, rgba=(0.1, 0.8, 0.4, 1.0)),
            *[
                Visual("point", f"turn_{i}", p[None, :], size=5e-4, rgba=(1.0, 0.2, 0.2, 0.9))
                for i, p in enumerate(self.vertices_W[1:-1])
            ],
        ]

    def plane_coordinates(self, p_W) -> np.ndarray:
        """Positions in the plane frame's x-y coordinates (m), shape (k, 2)."""
        X_PW = self.X_WP.inverse()
        return (X_PW @ np.asarray(p_W, dtype=float).reshape(-1, 3).T).T[:, :2]

    def plot(self, logs, kinematics, path):
        """Fig. 22.5-like: the tip's path against C₁, and the error against arc length."""
        from vf_drake.plotting import plt, save

        fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.8))
        self.draw_path(left, logs[0], kinematics)
        for i, log in enumerate(logs):
            arc, error = self.error_profile(log, kinematics)
            right.plot(arc * 1e3, error * 1e3, lw=0.8, label=f"trial {i}")
        self.mark_turns(right)
        right.axhline(self.config.tolerance * 1e3, color="k", ls=":", lw=0.8, label="ε₃")
        right.set_xlabel("arc length along C₁ (mm)")
        right.set_ylabel("tip error (mm)")
        h = logs[0].meta.get("control_period", float("nan"))
        right.set_title(f"tip error while following, control period {h * 1e3:g} ms", pad=14)
        right.legend(fontsize=8, loc="upper right")
        save(fig, path)

    def draw_path(self, ax, log, kinematics) -> None:
        """Draws C₁, the samples, the turns and the tip's path of ``log`` (mm, plane frame)."""
        curve = self.plane_coordinates(self.curve.polyline()) * 1e3
        samples = self.plane_coordinates(self.curve.samples_W) * 1e3
        turns = self.plane_coordinates(self.vertices_W[1:-1]) * 1e3
        tip = self.plane_coordinates(self.evaluate(log, kinematics)["p_tip"]) * 1e3
        ax.plot(curve[:, 0], curve[:, 1], "k-", lw=1.0, label="C₁ (b-spline)")
        ax.plot(samples[:, 0], samples[:, 1], "k.", ms=3, label="digitised samples")
        ax.plot(tip[:, 0], tip[:, 1], "C1-", lw=0.8, label="tool tip")
        for i, (x, y) in enumerate(turns):
            ax.plot(x, y, "rv", ms=6)
            ax.annotate(f"T{i + 1}", (x, y), textcoords="offset points", xytext=(4, 4))
        ax.set_aspect("equal")
        ax.set_xlabel("x in Π (mm)")
        ax.set_ylabel("y in Π (mm)")
        ax.set_title("tool tip against the reference b-spline")
        ax.legend(fontsize=8, loc="center", bbox_to_anchor=(0.5, 0.3))

    def mark_turns(self, ax) -> None:
        """Marks each turn's arc length (mm) with a labelled vertical line."""
        for i, (a, angle) in enumerate(zip(self.turn_arcs, self.turn_angles)):
            ax.axvline(a * 1e3, color="r", ls="--", lw=0.7)
            ax.text(
                a * 1e3,
                1.0,
                f"T{i + 1} {math.degrees(angle):.0f}°",
                transform=ax.get_xaxis_transform(),
                color="r",
                fontsize=8,
                ha="center",
                va="bottom",
            )


def plot_loop_period_study(task, runs, kinematics, path) -> None:
    """Fig. 22.6-like: the tip error against arc length for several control periods.

    Args:
        task: A :class:`PathFollowing` task (the same path in every run).
        runs: Control period (s) → that run's list of :class:`~vf_drake.logs.TrialLog`.
        kinematics: ``kinematics(frame, q)`` on the controller's plant.
        path: The image file to write.
    """
    from vf_drake.plotting import plt, save

    periods = sorted(runs, reverse=True)
    fig, axes = plt.subplots(
        1, len(periods) + 1, figsize=(4.2 * (len(periods) + 1), 4.2), squeeze=False
    )
    axes = axes[0]
    top = 0.0
    for ax, h in zip(axes, periods):
        peak = 0.0
        for log in runs[h]:
            arc, error = task.error_profile(log, kinematics)
            ax.plot(arc * 1e3, error * 1e3, lw=0.8)
            peak = max(peak, float(np.max(error, initial=0.0)) * 1e3)
        top = max(top, peak)
        ax.text(0.03, 0.95, f"max {peak:.3g} mm", transform=ax.transAxes, va="top")
        task.mark_turns(ax)
        ax.set_xlabel("arc length along C₁ (mm)")
        ax.set_title(f"control period {h * 1e3:g} ms", pad=14)
    for ax in axes[: len(periods)]:
        ax.set_ylim(0.0, 1.05 * top if top > 0 else 1.0)
    axes[0].set_ylabel("tip error (mm)")
    task.draw_path(axes[-1], runs[periods[-1]][0], kinematics)
    axes[-1].set_title("path and turns")
    save(fig, path)
