"""Anatomy-based constraints (§22.5, refs 32–33): a path through a sinus passage, shaft clear.

The paper's extension to sinus surgery: a 3-D model of the anatomy guides the tool tip along a
path inside a narrow passage while the tool shaft is kept out of the forbidden regions — the
passage walls. Here the anatomy is the generated sinus phantom
(``models/phantoms/make_sinus_phantom.py``): a gently curved tube entered through a nostril,
whose centreline is saved in the model as frames ``path_00`` … ``path_NN``.

Fixtures, in one phase while following and one holding at the end:

* VF3 on the tip along C, a b-spline through the centreline frames (the tangent line at the
  tip's closest point each tick, as in path following, §22.4.1);
* :class:`~vf_drake.fixtures.keep_clear.KeepClear` on the tool (its shaft capsule and handle)
  against the phantom's convex wall pieces: at least ``min_distance`` between them, from
  SceneGraph's geometry every tick;
* the surgeon's rotation, followed (a :class:`~vf_drake.fixtures.FollowInput` on rotation).

The surgeon pushes the tip along the path and steers the shaft so that it passes through the
nostril, levering it sideways now and then (``sway_deg``) as a hand does in a narrow passage —
enough to push the shaft into the walls were they not kept clear. With ``keep_clear: false``
the walls are not enforced (the comparison run: the metrics then show how deep the shaft goes).

Metrics (from the logged joint positions, as the paper does with the encoders):
``tip_path_error`` (mm, the tip's distance to C while following), ``penetration`` (mm, per tick:
how deep the shaft goes into the walls, 0 while clear — from this task's own SceneGraph queries,
independent of the controller's), ``clearance`` (mm, per trial: the smallest shaft-to-wall
distance), ``wall_query_us`` (µs, per trial: the median cost of the fixture's queries and
Jacobians at windows of consecutive logged configurations) and ``path_progress``.
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

from vf_drake.checks import non_negative, positive, task_frame
from vf_drake.curves import CurveLine, PathCurve
from vf_drake.errors import FixtureError, ModelError, ScenarioError
from vf_drake.fixtures import FollowInput, MoveAlongLine, StayOnPoint
from vf_drake.fixtures.keep_clear import KeepClear
from vf_drake.geometry import cross3, perpendicular_basis
from vf_drake.problem import Goal, Phase, TickContext
from vf_drake.tasks.base import Series, Task, Visual
from vf_drake.tasks.path_push import (
    CheckPathSettings,
    CheckStartOnPath,
    PushVelocity,
    RemainingPath,
)

#: Ticks (at most) whose queries are timed again for ``wall_query_us``: this many windows of
#: consecutive ticks, spread over the run.
TIMED_WINDOWS, TIMED_TICKS = 4, 400

#: Objective weight of the surgeon's rotation (m²/rad²): (10 mm)².
STEER_WEIGHT = 1e-4


@dataclass
class SinusPathTask:
    """Settings of the sinus path task (SI units unless the key says ``_deg``).

    Attributes:
        tip_frame: The task frame at the tool tip; its axis is the tool axis, toward the tip.
        path_prefix: The centreline frames of the phantom are this prefix + 00, 01, …; the
            path C is a b-spline through them, in order.
        entry_frame: The frame at the passage's entrance (the nostril): the surgeon aims the
            shaft through its origin.
        degree: The b-spline's degree.
        tolerance: ε₃ of VF3 on the tip (m).
        representation: ``exact`` or ``polyhedral`` for the VF3 bound.
        push_speed: The surgeon's speed along the path (m/s).
        stop_distance: The surgeon slows down over this last stretch (m).
        end_threshold: Once the tip's tracked closest point is within this of C's end, along
            C (m), the task holds the tip there.
        aim_gain: How fast the surgeon turns the shaft toward the line from the nostril to
            the tip (1/s).
        sway_deg: Amplitude of the surgeon's sideways levering of the shaft (deg).
        sway_hz: Its frequency (Hz).
        shaft_bodies: The robot bodies kept clear of the walls (the tool: shaft and handle).
        wall_bodies: The bodies of the forbidden anatomy (the phantom).
        min_distance: d_min between shaft and walls (m).
        influence_distance: Pairs farther apart are ignored (m).
        max_pairs: Rows of the walls' bound (the closest pairs).
        approach_time: τ of the walls' damped approach (s); 0 lets a step take the shaft
            right to d_min (see :class:`~vf_drake.fixtures.keep_clear.KeepClear`).
        keep_clear: Enforce the walls (false: the comparison run without the fixture).
        metric_distance: The largest clearance the metrics look for (m); beyond it the
            clearance reads as this value.
    """

    tip_frame: str = "tool_tip"
    path_prefix: str = "path_"
    entry_frame: str = "nostril"
    degree: int = 5
    tolerance: float = 5e-5
    representation: str = "exact"
    push_speed: float = 0.005
    stop_distance: float = 0.002
    end_threshold: float = 5e-4
    aim_gain: float = 2.0
    sway_deg: float = 6.0
    sway_hz: float = 0.25
    shaft_bodies: list[str] = field(default_factory=lambda: ["tool"])
    wall_bodies: list[str] = field(default_factory=lambda: ["sinus_passage"])
    min_distance: float = 5e-4
    influence_distance: float = 1.5e-3
    max_pairs: int = 8
    approach_time: float = 0.0
    keep_clear: bool = True
    metric_distance: float = 0.01

    def check(self, fail, frame_names) -> None:
        task_frame(fail, "task.tip_frame", self.tip_frame, frame_names)
        for name in ("path_prefix", "entry_frame"):
            if not getattr(self, name):
                fail(f"task.{name}", "must name frames of the phantom")
        CheckPathSettings(fail, self)
        non_negative(fail, "task.aim_gain", self.aim_gain, upper=100.0)
        non_negative(fail, "task.sway_deg", self.sway_deg, upper=45.0)
        positive(fail, "task.sway_hz", self.sway_hz, upper=10.0)
        for name in ("shaft_bodies", "wall_bodies"):
            if not getattr(self, name):
                fail(f"task.{name}", "must name at least one body")
        non_negative(fail, "task.min_distance", self.min_distance, upper=0.01)
        positive(fail, "task.influence_distance", self.influence_distance, upper=0.05)
        if self.influence_distance <= self.min_distance:
            fail("task.influence_distance", "must exceed task.min_distance")
        if isinstance(self.max_pairs, bool) or not isinstance(self.max_pairs, int):
            fail("task.max_pairs", f"must be an integer; got {self.max_pairs!r}")
        if not 1 <= self.max_pairs <= 64:
            fail("task.max_pairs", f"must be from 1 to 64; got {self.max_pairs!r}")
        non_negative(fail, "task.approach_time", self.approach_time, upper=1.0)
        positive(fail, "task.metric_distance", self.metric_distance, upper=0.1)


class SinusPath(Task):
    """The tip follows the passage's centreline; the shaft stays ``min_distance`` off the walls.

    Phases: ``follow_path`` (VF3 on the tip, the walls, the surgeon's rotation) until the tip is
    within ``end_threshold`` of C's end; then ``hold_at_end`` (VF1 on the tip, the walls, the
    rotation).
    """

    config_type = SinusPathTask

    def __init__(self, config, context):
        super().__init__(config, context)
        self.tip = context.frame(config.tip_frame, field="task.tip_frame")
        self.samples_W = self._PathSamples(context)
        try:
            self.entry_W = context.pose(config.entry_frame).translation().copy()
        except ModelError as e:
            raise ScenarioError(f"field 'task.entry_frame': {e}") from None
        try:
            self.curve = PathCurve(self.samples_W, degree=config.degree)
        except FixtureError as e:
            raise ScenarioError(f"field 'task.path_prefix': {e}") from None
        try:
            self.walls = KeepClear(
                "walls",
                context.plant,
                config.shaft_bodies,
                config.wall_bodies,
                min_distance=config.min_distance,
                influence_distance=config.influence_distance,
                max_pairs=config.max_pairs,
                frame=self.tip,
                approach_time=config.approach_time,
            )
        except FixtureError as e:
            raise ScenarioError(f"field 'task': {e}") from None
        self.tip_line = CurveLine(self.curve)
        self._intent_line = CurveLine(self.curve)
        self.end_W = self.curve.point(self.curve.end)
        options = {"tolerance": config.tolerance, "representation": config.representation}
        self._tip_on_path = MoveAlongLine("tip_on_path", self.tip, self.tip_line, **options)
        self._tip_at_end = StayOnPoint("tip_at_end", self.tip, self.end_W, **options)
        self._remaining = RemainingPath("tip_to_end", self.tip, self.tip_line)
        # Weighted as a rotation of the shaft about the tip seen 10 mm up it (1 rad ~ 10 mm), so
        # that the hand's levering does not outweigh the tip's progress along the path.
        self._steer = FollowInput(
            "steer_shaft", self.tip, components="rotation", weight=STEER_WEIGHT
        )
        self._sway_rate = 2.0 * math.pi * config.sway_hz
        self._sway = math.radians(config.sway_deg)
        self._query_context = None
        self._CheckStart(context)

    def _PathSamples(self, context) -> np.ndarray:
        """The centreline frames' origins in world (m), in order, shape (k, 3)."""
        plant = context.plant
        prefix = self.config.path_prefix
        points = []
        while plant.HasFrameNamed(f"{prefix}{len(points):02d}"):
            points.append(context.pose(f"{prefix}{len(points):02d}").translation().copy())
        if len(points) < self.config.degree + 1:
            raise ScenarioError(
                f"field 'task.path_prefix': the scene has {len(points)} frames named "
                f"'{prefix}00', '{prefix}01', …; a degree-{self.config.degree} path needs at "
                f"least {self.config.degree + 1} (is the sinus phantom in the scene?)"
            )
        return np.array(points)

    def _CheckStart(self, context) -> None:
        tip = context.kinematics(self.tip).p_WF
        CheckStartOnPath(self.curve, tip, field="task.path_prefix", fix="the phantom", digits=5)

    # ------------------------------------------------------------------ control

    def phases(self):
        walls = [self.walls] if self.config.keep_clear else []
        return [
            Phase(
                "follow_path",
                [self._tip_on_path, self._steer, *walls],
                goals=[Goal(self._remaining, self.config.end_threshold)],
            ),
            Phase("hold_at_end", [self._tip_at_end, self._steer, *walls]),
        ]

    def command_frame(self):
        return self.tip

    def Reset(self):
        """Forgets the surgeon's closest point on the path: a new run starts at its start."""
        self._intent_line.reset()

    def intent(self, t, kinematics, phase):
        """Push along the path (easing off at its end), aim the shaft through the nostril and
        sway it sideways about the tip."""
        k = kinematics[self.tip.name]
        v = np.zeros(3)
        if phase == 0:
            c = self.config
            v = PushVelocity(self._intent_line, self.curve, k.p_WF, c.push_speed, c.stop_distance)
        axis = k.axis_W
        aim = k.p_WF - self.entry_W
        length = math.sqrt(float(aim @ aim))
        omega = np.zeros(3)
        if length > 1e-6:
            omega = self.config.aim_gain * cross3(axis, aim / length)
        if self._sway > 0:
            B = perpendicular_basis(axis)
            w = self._sway_rate
            rate = self._sway * w
            omega = omega + rate * (
                math.cos(w * t) * B[:, 0] + 0.6 * math.cos(0.7 * w * t + 1.0) * B[:, 1]
            )
        return np.r_[omega, v]

    # ------------------------------------------------------------------ scoring

    def _Query(self):
        """(plant context, tick) of this task's own context of the control model."""
        if self._query_context is None:
            diagram = self.context.diagram
            if diagram is None:
                raise ScenarioError(
                    "the sinus path metrics query geometry: build the task with the control "
                    "model's diagram (TaskContext(..., diagram=model.diagram))"
                )
            root = diagram.CreateDefaultContext()
            plant_context = self.context.plant.GetMyMutableContextFromRoot(root)
            self._query_context = (
                root,
                plant_context,
                TickContext(self.context.plant, plant_context),
            )
        return self._query_context

    def clearances(self, q_log) -> np.ndarray:
        """The smallest shaft-to-wall signed distance at each logged q (m), capped at
        ``metric_distance``; negative means penetration; NaN where q is not finite. Shape
        (k,)."""
        _, plant_context, _ = self._Query()
        plant = self.context.plant
        cap = self.config.metric_distance
        out = np.empty(len(q_log))
        for i, q in enumerate(q_log):
            if not np.all(np.isfinite(q)):  # a real robot's stale reading
                out[i] = math.nan
                continue
            plant.SetPositions(plant_context, q)
            pairs = self.walls.ClosestPairs(plant_context, cap, limit=1)
            out[i] = pairs[0].distance if pairs else cap
        return out

    def query_cost_us(self, q_log) -> float:
        """The median wall time (µs) of the walls fixture's Prepare (queries and Jacobians) at
        up to :data:`TIMED_TICKS` of the logged configurations — what a control tick pays.

        They are timed in :data:`TIMED_WINDOWS` windows of consecutive ticks, in the run's
        order, so that the broadphase's candidates are reused as they were in the run."""
        _, plant_context, tick = self._Query()
        plant = self.context.plant
        width = max(1, min(TIMED_TICKS, len(q_log)) // TIMED_WINDOWS)
        starts = np.linspace(0, max(len(q_log) - width, 0), TIMED_WINDOWS).astype(int)
        index = np.unique((starts[:, None] + np.arange(width)).ravel().clip(0, len(q_log) - 1))
        times = []
        for i in index:
            plant.SetPositions(plant_context, q_log[i])
            start = time.perf_counter()
            self.walls.Prepare(tick)
            times.append((time.perf_counter() - start) * 1e6)
        return float(np.median(times)) if times else 0.0

    def evaluate(self, log, kinematics) -> dict:
        """Per-tick geometry of a trial from the logged q (SI): ``p_tip`` (k, 3), ``tip_error``
        (k,), ``arc`` (k,) arc length of the tip's closest point on C, ``clearance`` (k,)."""
        p = np.array([kinematics(self.tip, q).p_WF for q in log.q]).reshape(-1, 3)
        u = self.curve.tracked_parameters(p)  # as the tick tracks it
        return {
            "p_tip": p,
            "tip_error": np.linalg.norm(self.curve.points(u) - p, axis=1),
            "arc": np.asarray(self.curve.arc_length(u)),
            "clearance": self.clearances(log.q),
        }

    def metrics(self, log, kinematics):
        """The sinus path metrics of one trial (see the module docstring)."""
        e = self.evaluate(log, kinematics)
        following = np.asarray(log.phase) == 0
        progress = float(np.max(e["arc"]) / self.curve.length) if len(e["arc"]) else 0.0
        clearance = e["clearance"]
        return {
            "tip_path_error": Series(e["tip_error"][following] * 1e3, "mm"),
            "penetration": Series(np.maximum(0.0, -clearance) * 1e3, "mm"),
            "clearance": Series(
                np.array([clearance.min(initial=np.inf)]) * 1e3, "mm", False, "values"
            ),
            "wall_query_us": Series(np.array([self.query_cost_us(log.q)]), "us", False, "values"),
            "path_progress": Series(np.array([progress]), "fraction", False, "values"),
        }

    # ------------------------------------------------------------------ drawing

    def visuals(self):
        return [
            Visual("polyline", "path", self.curve.polyline(), rgba=(0.1, 0.4, 1.0, 1.0)),
            Visual(
                "point", "nostril", self.entry_W[None, :], size=6e-4, rgba=(0.2, 0.8, 0.3, 0.9)
            ),
            Visual("point", "path_end", self.end_W[None, :], size=5e-4, rgba=(1.0, 0.2, 0.2, 0.9)),
        ]

    def plot(self, logs, kinematics, path):
        """Tip error and shaft clearance against arc length along the path, every trial."""
        from vf_drake.plotting import plt, save

        fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True)
        for i, log in enumerate(logs):
            e = self.evaluate(log, kinematics)
            following = np.asarray(log.phase) == 0
            top.plot(
                e["arc"][following] * 1e3,
                e["tip_error"][following] * 1e3,
                lw=0.8,
                label=f"trial {i}",
            )
            bottom.plot(e["arc"] * 1e3, e["clearance"] * 1e3, lw=0.8, label=f"trial {i}")
        top.axhline(self.config.tolerance * 1e3, color="k", ls=":", lw=0.8, label="ε₃")
        top.set_ylabel("tip error (mm)")
        top.set_title("tip along the passage's centreline")
        top.legend(fontsize=8, loc="upper right")
        bottom.axhline(self.config.min_distance * 1e3, color="r", ls="--", lw=0.8, label="d_min")
        bottom.axhline(0.0, color="k", lw=0.8)
        bottom.set_ylabel("shaft clearance to the walls (mm)")
        bottom.set_xlabel("arc length along the path (mm)")
        bottom.legend(fontsize=8, loc="upper right")
        save(fig, path)
