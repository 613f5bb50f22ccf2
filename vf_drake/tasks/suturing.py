"""Application 3 (§22.4.3): suturing with a circular needle — the align and bite steps.

The needle tip is brought to the entry point a and the needle turned so that its tip follows
the ideal circle of radius r through a and the exit point b (see
:mod:`vf_drake.tasks.suturing_geometry`). Five substeps, as the paper describes them, each a
:class:`~vf_drake.problem.Phase` that the :class:`~vf_drake.sequencer.Sequencer` ends when its
goal errors fall below their thresholds:

1. ``align_tip`` — the tip moves on the line from its start to a (VF3) while the tip tangent
   turns only about the axis k̂ that carries it onto the inward surface normal −n̂ (VF4 with
   the roll held).
2. ``align_plane`` — the needle plane turns about the tangent until it holds the entry–exit
   line (its normal reaches m̂ = û × n̂); tip and tangent held (VF1 + VF2).
3. ``penetrate`` — the tip goes a small distance d into the tissue along the normal (VF3),
   tangent and plane held (VF2 + VF2).
4. ``align_entry`` — the tangent turns about m̂ to the entry direction ê; plane normal and tip
   held (VF2 + VF1).
5. ``bite`` — the needle centre stays on the ideal centre o and the plane normal on m̂ (VF1 +
   VF2), so rolling the tool about its axis drives the tip along the ideal circle to b.

In substeps 1–4 each goal measure is also a bound: its error may not grow
(:class:`~vf_drake.fixtures.only_closer.OnlyCloser`, the ε = 0 "approach" bound to first order,
following the user's input): "only those motions that bring the needle closer to the desired
position and orientation are allowed".

With ``manual: true`` no fixture acts (one ``FollowInput`` on the tip in every substep): the
same simulated surgeon, tremor, drift and aim error included, sutures free-hand; the goals
stand for the surgeon's own judgement of when a substep is done — the baseline of Table 22.1.

The paper: a 3/8-circle 30 mm needle, entry and exit 13.5 mm apart, ε = 0.5 mm and 0.25°;
entry and exit errors 0.6375 and 0.7742 mm with the robot (Optotrak), 2.1 mm free-hand.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RotationMatrix

from vf_drake.checks import choice, non_negative, positive, task_frame
from vf_drake.errors import FixtureError, ModelError, ScenarioError
from vf_drake.fixtures import (
    FollowInput,
    Line,
    MaintainDirection,
    MoveAlongLine,
    RotateAroundLine,
    StayOnPoint,
)
from vf_drake.fixtures.only_closer import OnlyCloser
from vf_drake.geometry import cross3, norm3, twist
from vf_drake.problem import Goal, Phase
from vf_drake.tasks.base import Series, Task, Visual
from vf_drake.tasks.suturing_geometry import (
    BiteGeometry,
    Crossings,
    rotation_taking,
    surface_crossings,
)

#: The substeps, in order (the paper's 1–5).
SUBSTEPS = ("align_tip", "align_plane", "penetrate", "align_entry", "bite")
ALIGN_TIP, ALIGN_PLANE, PENETRATE, ALIGN_ENTRY, BITE = range(5)
REPRESENTATIONS = ("exact", "polyhedral")

#: Objective weight of the goal measures. Their nominal motion follows the user's input in
#: every direction, also where a guide corrects (e.g. across VF3's line); at weight 1 the two
#: meet halfway and the tip strays ~5 µm from the line, at 0.1 ten times less. The guides
#: already follow the user along every direction they leave free.
MEASURE_WEIGHT = 0.1


@dataclass
class TipTrace:
    """The needle tip through one trial (see :meth:`Suturing.trace`).

    Attributes:
        p_tip_W: The tip's position at every tick (m), shape (k, 3).
        phase: The substep at every tick (0–4), shape (k,).
        crossings: Where the tip entered and left the tissue.
        scored: The ticks the path errors count, shape (k,): all but those of the bite after
            the tip has come out at the exit (the surgeon has finished the bite).
    """

    p_tip_W: np.ndarray
    phase: np.ndarray
    crossings: Crossings
    scored: np.ndarray


@dataclass
class SuturingTask:
    """Settings of the suturing task (SI unless the key says ``_deg``).

    Attributes:
        tip_frame: The task frame at the needle tip; its axis is the tip tangent (the
            direction the tip travels when the needle turns forward).
        center_frame: The task frame at the needle centre; its axis is the needle plane's
            normal (the tool axis, for the needle holder).
        entry_frame: A frame of the scene at the entry point a; its z axis is the surface
            normal n̂, out of the tissue (the tissue pad's ``entry``).
        exit_frame: A frame of the scene at the exit point b (the tissue pad's ``exit``).
        tolerance: ε of the positional fixtures (m); 0.5 mm as in the paper.
        tolerance_deg: ε of the angular fixtures (deg); 0.25° as in the paper.
        goal_tolerance: The distance below which a positional goal is met (m).
        goal_tolerance_deg: The angle below which an angular goal is met (deg).
        penetration_depth: d, how far substep 3 pushes the tip into the tissue (m).
        representation: ``exact`` or ``polyhedral`` for the guiding fixtures' bounds.
        manual: Free-hand baseline: no fixtures, the same surgeon and goals.
        approach_distance: The simulated surgeon slows down, proportionally, within this
            distance of a position target (m).
        approach_angle_deg: ... and within this angle of an orientation target (deg).
        penetration_speed: The surgeon's speed while penetrating (m/s).
        exit_margin_deg: How far past the exit point (in needle rotation) the surgeon drives
            the tip before stopping (deg).
    """

    tip_frame: str = "needle_tip"
    center_frame: str = "needle_center"
    entry_frame: str = "entry"
    exit_frame: str = "exit"
    tolerance: float = 5e-4
    tolerance_deg: float = 0.25
    goal_tolerance: float = 5e-5
    goal_tolerance_deg: float = 0.25
    penetration_depth: float = 3e-4
    representation: str = "exact"
    manual: bool = False
    approach_distance: float = 0.002
    approach_angle_deg: float = 5.0
    penetration_speed: float = 0.001
    exit_margin_deg: float = 15.0

    def check(self, fail, frame_names) -> None:
        """Calls ``fail(field, message)`` on the first bad value; ``frame_names``: task frames."""
        for name in ("tip_frame", "center_frame"):
            value = getattr(self, name)
            task_frame(fail, f"task.{name}", value, frame_names)
        for name in ("entry_frame", "exit_frame"):
            if not getattr(self, name):
                fail(f"task.{name}", "needs the name of a frame of the scene")
        positive(fail, "task.tolerance", self.tolerance, upper=0.01)
        positive(fail, "task.tolerance_deg", self.tolerance_deg, upper=10.0)
        positive(fail, "task.goal_tolerance", self.goal_tolerance, upper=0.01)
        positive(fail, "task.goal_tolerance_deg", self.goal_tolerance_deg, upper=10.0)
        positive(fail, "task.penetration_depth", self.penetration_depth, upper=0.005)
        if self.goal_tolerance >= self.penetration_depth:
            fail(
                "task.goal_tolerance",
                f"must be < penetration_depth ({self.penetration_depth:g} m), or substep 3 "
                f"would end before the tip goes in; got {self.goal_tolerance:g}",
            )
        choice(fail, "task.representation", self.representation, REPRESENTATIONS)
        positive(fail, "task.approach_distance", self.approach_distance, upper=0.1)
        positive(fail, "task.approach_angle_deg", self.approach_angle_deg, upper=90.0)
        positive(fail, "task.penetration_speed", self.penetration_speed, upper=0.1)
        non_negative(fail, "task.exit_margin_deg", self.exit_margin_deg, upper=60.0)


class Suturing(Task):
    """The align and bite steps of suturing with a circular needle, in five phases."""

    config_type = SuturingTask

    def __init__(self, config, context):
        super().__init__(config, context)
        self.tip = context.frame(config.tip_frame, field="task.tip_frame")
        self.center = context.frame(config.center_frame, field="task.center_frame")
        X_WA = _scene_pose(context, config.entry_frame, "task.entry_frame")
        X_WB = _scene_pose(context, config.exit_frame, "task.exit_frame")
        tip0 = context.kinematics(self.tip)
        center0 = context.kinematics(self.center)
        self.needle_radius = norm3(tip0.p_WF - center0.p_WF)
        try:
            self.geometry = BiteGeometry.Make(
                X_WA.translation(),
                X_WB.translation(),
                X_WA.rotation().col(2),
                self.needle_radius,
            )
        except FixtureError as e:
            raise ScenarioError(f"field 'task.entry_frame': {e}") from None
        g = self.geometry
        self.start_W = tip0.p_WF.copy()
        self.depth_point_W = g.entry_W - config.penetration_depth * g.normal_W
        self.targets = self._target_orientations(tip0.R_WF)
        approach = g.entry_W - self.start_W
        self.approach_line = Line(g.entry_W, approach if norm3(approach) > 1e-6 else g.normal_W)
        self.normal_line = Line(g.entry_W, g.normal_W)
        try:
            self._phases = self._manual_phases() if config.manual else self._fixture_phases()
        except FixtureError as e:
            raise ScenarioError(f"field 'task': {e}") from None
        self._approach_angle = math.radians(config.approach_angle_deg)
        self._stop_angle = g.arc_angle + math.radians(config.exit_margin_deg)

    # ------------------------------------------------------------------ set-up

    def _target_orientations(self, R_WT0: np.ndarray) -> list[np.ndarray]:
        """R_WT (3×3) of the tip frame at the end of substeps 1–4, from the start R_WT0.

        The tip frame's columns are (radial x̂, −plane normal, tangent): see the needle holder.
        """
        g = self.geometry
        inward = -g.normal_W
        tangent0 = R_WT0[:, 2]
        # Substep 1 turns about k̂ ∝ t̂₀ × (−n̂) only: the smallest turn of the tangent onto −n̂.
        R1 = rotation_taking(tangent0, inward) @ R_WT0
        self.tangent_axis_W = _turn_axis(tangent0, inward, R_WT0[:, 0])
        plane1 = -R1[:, 1]
        R2 = rotation_taking(plane1, g.plane_normal_W, about=g.normal_W) @ R1
        R4 = rotation_taking(inward, g.entry_direction_W, about=g.plane_normal_W) @ R2
        return [R1, R2, R2, R4]

    def _goals(self) -> list[list[Goal]]:
        """Each substep's goals, on measures whose error may not grow (:class:`OnlyCloser`).

        In the fixture mode the measures join their substep's program, so that in substeps 1–4
        only motions that bring the needle closer to its target are allowed.
        """
        c = self.config
        g = self.geometry
        tip, center = self.tip, self.center
        position, angle = c.goal_tolerance, math.radians(c.goal_tolerance_deg)

        def closer(measure):
            return OnlyCloser(measure, weight=MEASURE_WEIGHT)

        return [
            [
                Goal(closer(StayOnPoint("tip_to_entry", tip, g.entry_W, tolerance=0.0)), position),
                Goal(closer(MaintainDirection("tangent_to_normal", tip, -g.normal_W)), angle),
            ],
            [Goal(closer(MaintainDirection("plane_to_chord", center, g.plane_normal_W)), angle)],
            [
                Goal(
                    closer(StayOnPoint("tip_to_depth", tip, self.depth_point_W, tolerance=0.0)),
                    position,
                )
            ],
            [Goal(closer(MaintainDirection("tangent_to_entry", tip, g.entry_direction_W)), angle)],
            [],
        ]

    def _guides(self) -> list[list]:
        """Each substep's guiding fixtures (the paper's VF3 + VF4, VF1 + VF2, ...)."""
        c = self.config
        g = self.geometry
        rep = {"representation": c.representation}
        eps, eps_r = c.tolerance, math.radians(c.tolerance_deg)
        tip, center = self.tip, self.center
        tangent_on_normal = MaintainDirection(
            "tangent_on_normal", tip, -g.normal_W, tolerance=eps_r, **rep
        )
        plane_on_chord = MaintainDirection(
            "plane_on_chord", center, g.plane_normal_W, tolerance=eps_r, **rep
        )
        return [
            [
                MoveAlongLine("tip_line", tip, self.approach_line, tolerance=eps, **rep),
                RotateAroundLine(
                    "tangent_turn",
                    tip,
                    self.tangent_axis_W,
                    tolerance=eps_r,
                    hold_roll=True,
                    **rep,
                ),
            ],
            [StayOnPoint("tip_on_entry", tip, g.entry_W, tolerance=eps, **rep), tangent_on_normal],
            [
                MoveAlongLine("tip_on_normal", tip, self.normal_line, tolerance=eps, **rep),
                tangent_on_normal,
                plane_on_chord,
            ],
            [
                StayOnPoint("tip_at_depth", tip, self.depth_point_W, tolerance=eps, **rep),
                plane_on_chord,
            ],
            [
                StayOnPoint("center_on_ideal", center, g.center_W, tolerance=eps, **rep),
                plane_on_chord,
            ],
        ]

    def _fixture_phases(self) -> list[Phase]:
        goals = self._goals()
        return [
            Phase(name, [*guides, *(goal.measure for goal in goals[i])], goals[i])
            for i, (name, guides) in enumerate(zip(SUBSTEPS, self._guides()))
        ]

    def _manual_phases(self) -> list[Phase]:
        """The free-hand baseline: the same substeps and goals, no bounds."""
        hand = FollowInput("free_hand", self.tip)
        return [Phase(name, [hand], goals) for name, goals in zip(SUBSTEPS, self._goals())]

    # ------------------------------------------------------------------- task

    def phases(self):
        return self._phases

    def command_frame(self):
        return self.tip

    def intent_frames(self):
        return [self.tip, self.center]

    def intent(self, t, kinematics, phase):
        """The surgeon's intent in each substep, as a twist of the tip (rad/s, m/s).

        Substeps 1–4: move and turn the tip toward the substep's target pose, slowing down
        near it. Bite: roll the needle about its own centre and plane normal, as a surgeon
        turns the wrist, until the tip is ``exit_margin_deg`` past the exit point.
        """
        tip = kinematics[self.tip.name]
        g = self.geometry
        if phase >= BITE:
            center = kinematics[self.center.name]
            if float(g.angle_of(tip.p_WF)) >= self._stop_angle:
                return np.zeros(6)
            omega = self.context.surgeon.angular_speed * center.axis_W
            return twist(omega, cross3(omega, tip.p_WF - center.p_WF))
        phase = max(phase, 0)
        if phase in (ALIGN_TIP, ALIGN_PLANE):
            target, speed = g.entry_W, self.context.surgeon.speed
        else:
            target, speed = self.depth_point_W, self.config.penetration_speed
        v = _approach(target - tip.p_WF, speed, self.config.approach_distance)
        omega = _turn(
            self.targets[phase] @ tip.R_WF.T,
            self.context.surgeon.angular_speed,
            self._approach_angle,
        )
        return twist(omega, v)

    # ---------------------------------------------------------------- metrics

    def metrics(self, log, kinematics):
        g = self.geometry
        trace = self.trace(log, kinematics)
        p_tip, phase, crossings = trace.p_tip_W, trace.phase, trace.crossings
        bite = trace.scored & (phase == BITE)
        entry = _distance_mm(crossings.entry_W, g.entry_W)
        exit_ = _distance_mm(crossings.exit_W, g.exit_W)
        reached = set(phase.tolist()) & set(range(len(SUBSTEPS)))
        durations = self._substep_durations(log.t, phase, crossings.exit_time)
        m = g.plane_normal_W
        planes = [kinematics(self.center, q).axis_W for q in log.q[bite]]
        plane_error = [math.degrees(math.atan2(norm3(cross3(a, m)), a @ m)) for a in planes]
        depth = -float(np.min(g.height(p_tip[bite]))) * 1e3 if bite.any() else np.nan
        path = self.path_error(p_tip, phase)[trace.scored]
        result = {
            "entry_error": Series(np.array([entry]), "mm", per_tick=False),
            "exit_error": Series(np.array([exit_]), "mm", per_tick=False),
            "needle_path_error": Series(g.distance_to_circle(p_tip[bite]) * 1e3, "mm"),
            "bite_plane_error": Series(np.array(plane_error), "deg"),
            "tip_path_error": Series(path * 1e3, "mm"),
            "substep_durations": Series(durations, "s", per_tick=False, group="values"),
            "substeps_reached": Series(
                np.array([float(len(reached))]), "", per_tick=False, group="values"
            ),
            "bite_depth": Series(np.array([depth]), "mm", per_tick=False, group="values"),
        }
        for i, name in enumerate(SUBSTEPS):
            result[f"substep_duration.{i + 1}_{name}"] = Series(
                durations[i : i + 1], "s", per_tick=False, group="values"
            )
        return result

    def trace(self, log, kinematics) -> TipTrace:
        """The needle tip's path in one trial, its substeps and where it crossed the surface."""
        g = self.geometry
        p_tip = np.array([kinematics(self.tip, q).p_WF for q in log.q]).reshape(-1, 3)
        phase = np.asarray(log.phase, dtype=float).round().astype(int)
        crossings = surface_crossings(p_tip, g.height(p_tip), log.t)
        scored = np.ones(len(p_tip), dtype=bool)
        if crossings.exit_time is not None:
            scored &= ~((phase == BITE) & (log.t > crossings.exit_time))
        return TipTrace(p_tip, phase, crossings, scored)

    def path_error(self, p_W: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """The tip's distance (m) from each substep's ideal path, shape (k,).

        Substep 1: the line to a; 2: the point a; 3: the normal line through a; 4: the point
        a − d n̂; 5 (bite): the ideal circle.
        """
        g = self.geometry
        out = np.full(len(p_W), np.nan)
        paths = {
            ALIGN_TIP: lambda p: _distance_to_line(p, self.approach_line),
            ALIGN_PLANE: lambda p: np.linalg.norm(p - g.entry_W, axis=1),
            PENETRATE: lambda p: _distance_to_line(p, self.normal_line),
            ALIGN_ENTRY: lambda p: np.linalg.norm(p - self.depth_point_W, axis=1),
            BITE: g.distance_to_circle,
        }
        for index, distance in paths.items():
            rows = phase == index
            if rows.any():
                out[rows] = distance(p_W[rows])
        return out

    def _substep_durations(self, t, phase, exit_time) -> np.ndarray:
        """Seconds spent in each substep (NaN if never reached); the bite runs to the exit."""
        durations = np.full(len(SUBSTEPS), np.nan)
        for i in range(len(SUBSTEPS)):
            rows = np.flatnonzero(phase == i)
            if rows.size == 0:
                continue
            start = t[rows[0]]
            if i == BITE:
                end = exit_time if exit_time is not None and exit_time > start else t[-1]
            else:
                after = np.flatnonzero(phase > i)
                end = t[after[0]] if after.size else t[-1]
            durations[i] = end - start
        return durations

    # ------------------------------------------------------------ appearance

    def visuals(self):
        g = self.geometry
        red, green, blue = (1.0, 0.2, 0.2, 0.9), (0.2, 0.8, 0.3, 0.9), (0.2, 0.6, 1.0, 0.8)
        arc = g.point_at(np.linspace(0.0, g.arc_angle, 48))
        circle_color = (1.0, 0.8, 0.1, 0.9)
        return [
            Visual("point", "entry", g.entry_W[None, :], size=0.0006, rgba=red),
            Visual("point", "exit", g.exit_W[None, :], size=0.0006, rgba=green),
            Visual(
                "line",
                "approach_line",
                np.vstack((self.start_W, g.entry_W)),
                rgba=blue,
                phase=ALIGN_TIP,
            ),
            Visual(
                "line",
                "surface_normal",
                np.vstack((g.entry_W + 0.008 * g.normal_W, g.entry_W)),
                rgba=blue,
                phase=ALIGN_PLANE,
            ),
            Visual(
                "line", "chord", np.vstack((g.entry_W, g.exit_W)), rgba=blue, phase=ALIGN_PLANE
            ),
            Visual(
                "line",
                "penetration",
                np.vstack((g.entry_W + 0.004 * g.normal_W, self.depth_point_W)),
                rgba=blue,
                phase=PENETRATE,
            ),
            Visual(
                "line",
                "entry_direction",
                np.vstack((self.depth_point_W, self.depth_point_W + 0.006 * g.entry_direction_W)),
                rgba=blue,
                phase=ALIGN_ENTRY,
            ),
            Visual(
                "circle",
                "ideal_circle",
                g.center_W[None, :],
                direction=g.plane_normal_W,
                size=g.radius,
                rgba=(1.0, 0.8, 0.1, 0.35),
                phase=BITE,
            ),
            Visual("polyline", "ideal_path", arc, rgba=circle_color),
            Visual(
                "point",
                "ideal_center",
                g.center_W[None, :],
                size=0.0004,
                rgba=circle_color,
                phase=BITE,
            ),
        ]

    def plot(self, logs, kinematics, path):
        plot_suturing(self, logs, kinematics, path)


def _distance_mm(p_W, target_W) -> float:
    """|p − target| in mm, or NaN when there is no point (the tip never crossed)."""
    return float("nan") if p_W is None else norm3(p_W - target_W) * 1e3


def _scene_pose(context, name, field):
    try:
        return context.pose(name)
    except ModelError as e:
        raise ScenarioError(f"field '{field}': {e}") from None


def _turn_axis(from_W, to_W, fallback_W) -> np.ndarray:
    """The unit axis k̂ ∝ from × to of the smallest turn; ``fallback_W`` if they are parallel."""
    axis = np.cross(from_W, to_W)
    s = float(np.linalg.norm(axis))
    return axis / s if s > 1e-9 else np.asarray(fallback_W, dtype=float)


def _approach(offset_W: np.ndarray, speed: float, slow_distance: float) -> np.ndarray:
    """A velocity (m/s) toward ``offset_W``: ``speed``, proportionally slower near it."""
    distance = norm3(offset_W)
    return offset_W * (speed / max(distance, slow_distance))


def _turn(R_error: np.ndarray, angular_speed: float, slow_angle: float) -> np.ndarray:
    """An angular velocity (rad/s) turning through ``R_error`` (3×3), slower near the end."""
    angle_axis = RotationMatrix(R_error).ToAngleAxis()
    angle = angle_axis.angle()
    return angle_axis.axis() * (angle * angular_speed / max(angle, slow_angle))


def _distance_to_line(p_W: np.ndarray, line: Line) -> np.ndarray:
    """Distances (m) of the points (k, 3) from a fixed line."""
    L0, d = line.line_at(None)
    r = p_W - L0
    return np.linalg.norm(r - np.outer(r @ d, d), axis=1)


__all__ = ["SUBSTEPS", "Suturing", "SuturingTask"]


def plot_suturing(task: Suturing, logs, kinematics, path) -> None:
    """A figure like Fig. 22.10: the tip's error against the ideal path in each substep.

    Top row: one panel per substep, the tip's distance (mm) from that substep's ideal path
    (:meth:`Suturing.path_error`) against the time since the substep began, every trial
    overlaid. Bottom: the tip's path in the needle plane during the bite against the ideal
    circle, the tissue surface and the entry and exit points.
    """
    import matplotlib.pyplot as plt

    from vf_drake.plotting import save

    g = task.geometry
    fig = plt.figure(figsize=(13, 7))
    grid = fig.add_gridspec(2, len(SUBSTEPS), height_ratios=(1.0, 1.3))
    panels = [fig.add_subplot(grid[0, i]) for i in range(len(SUBSTEPS))]
    plane = fig.add_subplot(grid[1, :])
    # In-plane axes: û along the chord, n̂ out of the tissue, origin at the chord's midpoint.
    middle = 0.5 * (g.entry_W + g.exit_W)
    for k, log in enumerate(logs):
        trace = task.trace(log, kinematics)
        p_tip, phase = trace.p_tip_W, trace.phase
        error = task.path_error(p_tip, phase) * 1e3
        for i, ax in enumerate(panels):
            rows = np.flatnonzero((phase == i) & trace.scored)
            if rows.size:
                ax.plot(log.t[rows] - log.t[rows[0]], error[rows], lw=0.8, color=f"C{k}")
        rows = phase == BITE
        rel = p_tip[rows] - middle
        plane.plot(
            rel @ g.chord_W * 1e3,
            rel @ g.normal_W * 1e3,
            lw=1.0,
            color=f"C{k}",
            label=f"tip, seed {log.meta.get('seed', k)}",
        )
    for i, ax in enumerate(panels):
        ax.set_title(f"{i + 1}. {SUBSTEPS[i]}", fontsize=9)
        ax.set_xlabel("time in substep (s)", fontsize=8)
        ax.tick_params(labelsize=7)
    panels[0].set_ylabel("tip error vs ideal path (mm)")
    angles = np.linspace(-0.3, g.arc_angle + 0.3, 200)
    ideal = g.point_at(angles) - middle
    plane.plot(ideal @ g.chord_W * 1e3, ideal @ g.normal_W * 1e3, "k:", label="ideal circle")
    half = 0.6 * g.radius * 1e3
    plane.plot([-half, half], [0.0, 0.0], color="0.5", lw=2, label="tissue surface")
    for point, name, color in ((g.entry_W, "entry", "r"), (g.exit_W, "exit", "g")):
        rel = point - middle
        plane.plot(rel @ g.chord_W * 1e3, rel @ g.normal_W * 1e3, "o", color=color, label=name)
    plane.set_aspect("equal")
    plane.set_xlabel("along the entry–exit line (mm)")
    plane.set_ylabel("height above the surface (mm)")
    plane.set_title("bite: the tip's path in the needle plane")
    plane.legend(loc="upper center", ncol=5, fontsize=8)
    fig.suptitle(logs[0].meta.get("scenario", "suturing"))
    save(fig, path)
