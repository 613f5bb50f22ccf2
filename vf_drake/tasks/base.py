"""What a task is: its fixtures and phases, what the surgeon intends, and how it is scored.

A task is built from its scenario config (a dataclass loaded from YAML, tagged in the file as
e.g. ``task: !VirtualRcmTask``) and a :class:`TaskContext` — the controller's plant at the
initial configuration. It gives:

* :meth:`Task.phases` — the fixtures (and goals) the controller enforces;
* :meth:`Task.intent` — what the simulated surgeon is trying to do, as a desired spatial
  velocity of the command frame; tremor, drift and aim error are added by the surgeon;
* :meth:`Task.metrics` — the task's error series, computed from the logged joint positions
  with the robot's kinematics, as the paper does with the encoders;
* :meth:`Task.visuals` — the fixture geometry to draw in Meshcat.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from vf_drake.errors import ScenarioError, format_choices
from vf_drake.kinematics import FrameKinematics, TaskFrame, TaskFrameEvaluator
from vf_drake.problem import Phase


@dataclass
class Series:
    """One metric of one trial.

    Attributes:
        values: Per-tick values (or a single value), in ``unit``.
        unit: e.g. ``"mm"``, ``"deg"``, ``""``.
        per_tick: True for a time series (its max is over ticks), False for a per-trial scalar.
        group: ``"errors"`` (an error: smaller is better) or ``"values"`` (e.g. progress).
    """

    values: np.ndarray
    unit: str
    per_tick: bool = True
    group: str = "errors"


@dataclass
class Visual:
    """A piece of fixture geometry to draw (SI units, world frame).

    Attributes:
        kind: ``"point"``, ``"line"``, ``"polyline"``, ``"plane"``, ``"cone"`` or ``"circle"``.
        name: Path below ``/fixtures`` in Meshcat.
        points: The geometry's points (m), shape (k, 3): a point; a line's two ends; a
            polyline's vertices; a plane's centre; a cone's apex; a circle's centre.
        direction: A line's or cone's axis, a plane's or circle's normal (unit), or None.
        size: A point's radius, a plane's half-width, a cone's length, a circle's radius (m).
        angle: A cone's half-angle (rad).
        rgba: Colour.
        phase: Shown only while this phase is active; None shows it always.
    """

    kind: str
    name: str
    points: np.ndarray
    direction: np.ndarray | None = None
    size: float = 0.002
    angle: float = 0.0
    rgba: tuple = (0.1, 0.6, 1.0, 0.6)
    phase: int | None = None


class TaskContext:
    """What a task may look at while it is built: the controller's plant at q0.

    Args:
        plant: The controller's finalized plant (robot, tool and welded phantoms).
        q0: The initial joint positions (rad or m).
        task_frames: The scenario's task frames, by name.
        surgeon: The scenario's :class:`~vf_drake.inputs.config.SurgeonConfig`.
        diagram: The built Diagram holding ``plant`` and its SceneGraph (the control model),
            for tasks that query geometry (e.g. in their metrics); None if not available.
    """

    def __init__(self, plant, q0: np.ndarray, task_frames: dict, surgeon, diagram=None):
        self.plant = plant
        self.diagram = diagram
        self.q0 = np.asarray(q0, dtype=float)
        self.task_frames = dict(task_frames)
        self.surgeon = surgeon
        self._context = plant.CreateDefaultContext()
        plant.SetPositions(self._context, self.q0)

    def frame(self, name: str, *, field: str = "task") -> TaskFrame:
        """The scenario's task frame ``name``; ScenarioError listing the valid ones if absent."""
        if name not in self.task_frames:
            raise ScenarioError(
                f"field '{field}': no task frame '{name}'; valid choices: "
                f"{format_choices(self.task_frames) or '(none: add task_frames)'}"
            )
        return self.task_frames[name]

    def pose(self, frame_name: str) -> RigidTransform:
        """X_WF at q0 of any frame of the plant (robot, tool or phantom), by name."""
        from vf_drake.kinematics import _find_frame

        frame = _find_frame(self.plant, frame_name, None)
        return frame.CalcPoseInWorld(self._context)

    def kinematics(self, frame: TaskFrame, q: np.ndarray | None = None) -> FrameKinematics:
        """The task frame's kinematics at q (default q0)."""
        if q is not None:
            self.plant.SetPositions(self._context, q)
        result = TaskFrameEvaluator(self.plant, frame).Calc(self._context)
        if q is not None:
            self.plant.SetPositions(self._context, self.q0)
        return result


class Task(ABC):
    """Base class of the tasks. Subclasses set :attr:`config_type` and implement the rest."""

    #: The scenario config dataclass this task is built from.
    config_type: type = type(None)

    def __init__(self, config, context: TaskContext):
        self.config = config
        self.context = context

    @abstractmethod
    def phases(self) -> list[Phase]:
        """The phases (one for a single-step task), each with its fixtures and goals."""

    @abstractmethod
    def command_frame(self) -> TaskFrame:
        """The task frame whose spatial velocity the user's input commands."""

    @abstractmethod
    def intent(self, t: float, kinematics: dict, phase: int) -> np.ndarray:
        """What the surgeon is trying to do now: [ω; v] of the command frame (rad/s, m/s).

        Args:
            t: Time (s).
            kinematics: :class:`FrameKinematics` of :meth:`intent_frames`, by frame name.
            phase: The active phase.
        """

    def Reset(self) -> None:
        """Forgets what :meth:`intent` tracks from sample to sample (a path's closest point),
        for a new run from the start; the surgeon calls it at initialization. The default has
        nothing to forget."""
        return None

    def trace_frame(self) -> TaskFrame:
        """The frame whose path Meshcat traces; the command frame by default."""
        return self.command_frame()

    def intent_frames(self) -> list[TaskFrame]:
        """Frames whose kinematics :meth:`intent` needs; the command frame by default."""
        return [self.command_frame()]

    def metrics(self, log, kinematics) -> dict:
        """The task's metrics of one trial, by name → :class:`Series`.

        Args:
            log: The trial's :class:`~vf_drake.logs.TrialLog`.
            kinematics: ``kinematics(frame, q) -> FrameKinematics`` on the controller's plant.
        """
        return {}

    def visuals(self) -> list[Visual]:
        """The fixture geometry to draw in Meshcat."""
        return []

    def plot(self, logs, kinematics, path) -> None:
        """Writes the task's figure (like the paper's) for the given trials; optional."""
        from vf_drake.plotting import plot_fixture_errors

        plot_fixture_errors(logs, path)
