"""Fixture geometry and the tool's trace in Meshcat.

:func:`DrawVisual` draws one :class:`~vf_drake.tasks.base.Visual` (points, lines, polylines,
planes, cones, circles). :class:`FixtureVisualizer` draws a task's visuals once, shows only the
active phase's, names the phase in a read-only slider, and traces the command frame.
"""

import math

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from vf_drake.errors import VfDrakeError
from vf_drake.geometry import perpendicular_basis, unit
from vf_drake.kinematics import SetFinitePositions, TaskFrameEvaluator

ROOT = "/fixtures"

#: Meshcat's host when none is given: this machine only. Drake's own default ("*") listens on
#: every network interface, which exposes the robot's view to the whole network.
DEFAULT_HOST = "localhost"


def StartMeshcat(host: str = DEFAULT_HOST, port: int | None = None) -> Meshcat:
    """Starts Meshcat listening on ``host`` (localhost by default) and a free port from 7000.

    To reach it from another machine, pass ``host="0.0.0.0"`` (or the CLI's
    ``--meshcat-host 0.0.0.0``) deliberately — anyone on the network can then watch.

    Raises:
        VfDrakeError: Meshcat cannot listen there (not an address of this machine, or the
            port is taken).
    """
    try:
        return Meshcat(MeshcatParams(host=host, port=port))
    except RuntimeError as e:  # a host that is not this machine's address, or a busy port
        where = f"host {host!r}" + ("" if port is None else f", port {port}")
        raise VfDrakeError(f"Meshcat cannot listen on {where}: {e}") from None


def DrawVisual(meshcat, visual) -> str:
    """Draws ``visual`` under ``/fixtures``; returns its Meshcat path."""
    path = f"{ROOT}/{visual.name}"
    rgba = Rgba(*visual.rgba)
    points = np.asarray(visual.points, dtype=float).reshape(-1, 3)
    if visual.kind == "point":
        meshcat.SetObject(path, Sphere(visual.size), rgba)
        meshcat.SetTransform(path, RigidTransform(points[0]))
    elif visual.kind in ("line", "polyline"):
        meshcat.SetLine(path, points.T, 2.0, rgba)
    elif visual.kind == "circle":
        meshcat.SetLine(path, _circle(points[0], visual.direction, visual.size).T, 2.0, rgba)
    elif visual.kind == "plane":
        vertices, faces = _square(points[0], visual.direction, visual.size)
        meshcat.SetTriangleMesh(path, vertices.T, faces.T, rgba)
    elif visual.kind == "cone":
        vertices, faces = _cone(points[0], visual.direction, visual.size, visual.angle)
        meshcat.SetTriangleMesh(path, vertices.T, faces.T, rgba)
    else:
        raise ValueError(f"unknown visual kind '{visual.kind}'")
    return path


def _circle(center, normal, radius, count=96):
    B = perpendicular_basis(unit(normal))
    theta = np.linspace(0.0, 2.0 * math.pi, count)
    return center + radius * (np.cos(theta)[:, None] * B[:, 0] + np.sin(theta)[:, None] * B[:, 1])


def _square(center, normal, half_width):
    B = perpendicular_basis(unit(normal))
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    vertices = np.array([center + half_width * (a * B[:, 0] + b * B[:, 1]) for a, b in corners])
    return vertices, np.array([[0, 1, 2], [0, 2, 3]])


def _cone(apex, axis, length, angle, count=48):
    axis = unit(axis)
    rim = _circle(apex + length * math.cos(angle) * axis, axis, length * math.sin(angle), count)
    vertices = np.vstack((apex, rim))
    faces = np.array([[0, 1 + i, 1 + (i + 1) % count] for i in range(count)])
    return vertices, faces


class FixtureVisualizer(LeafSystem):
    """Draws the task's fixture geometry, the active phase and the trace of the task's frame.

    The active phase's geometry is shown and the others' hidden; its name appears in Meshcat's
    controls panel ("phase 2/5: align_plane").

    .. pydrake_system::

        name: FixtureVisualizer
        input_ports:
        - robot_state
        - phase

    Args:
        meshcat: The Meshcat to draw in.
        task: The task (its ``visuals`` and ``trace_frame``).
        plant: The controller's plant (kinematics of the traced frame).
        phases: The phase names, for the "phase" read-out.
        period: Redraw period (s).
        trace_points: How many past positions the trace keeps.
    """

    def __init__(self, meshcat, task, plant, *, phases, period=1 / 30, trace_points=4000):
        super().__init__()
        self._meshcat = meshcat
        self._task = task
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._traced = TaskFrameEvaluator(plant, task.trace_frame())
        self._phases = list(phases)
        self._trace = []
        self._trace_points = trace_points
        self._paths = []
        self._shown_phase = None
        n = plant.num_positions()
        self._n = n
        self._state = self.DeclareVectorInputPort("robot_state", 2 * n)
        self._phase = self.DeclareVectorInputPort("phase", 1)
        self.DeclareInitializationPublishEvent(self._Draw)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._Update)

    def _Draw(self, context):
        self._meshcat.Delete(ROOT)
        q = self._state.Eval(context)[: self._n]
        if not SetFinitePositions(self._plant, self._plant_context, q):
            q = np.zeros(self._n)  # a state not finite yet: draw at the model's zero
            self._plant.SetPositions(self._plant_context, q)
        p = self._traced.Calc(self._plant_context).p_WF
        # Look at the tool from the front right, close enough to see millimetres.
        self._meshcat.SetCameraPose(p + np.array([0.45, -0.55, 0.25]), p)
        self._trace = []
        self._paths = [(DrawVisual(self._meshcat, v), v.phase) for v in self._task.visuals()]
        self._shown_phase = None
        self._Update(context)

    def _ShowPhaseName(self, phase: int) -> None:
        # Meshcat has no text label; a control named after the phase reads as one.
        label = self.PhaseLabel(phase)
        for name in self._meshcat.GetButtonNames():
            if name.startswith("phase "):
                self._meshcat.DeleteButton(name)
        self._meshcat.AddButton(label)

    def PhaseLabel(self, phase: int) -> str:
        """The text shown in Meshcat's controls for ``phase``, e.g. "phase 2/5: align_plane"."""
        name = self._phases[phase] if 0 <= phase < len(self._phases) else "?"
        return f"phase {phase + 1}/{len(self._phases)}: {name}"

    def _Update(self, context):
        phase = round(self._phase.Eval(context)[0]) if self._phase.HasValue(context) else 0
        if phase != self._shown_phase:
            for path, only in self._paths:
                self._meshcat.SetProperty(path, "visible", only is None or only == phase)
            if len(self._phases) > 1:
                self._ShowPhaseName(phase)
            self._shown_phase = phase
        q = self._state.Eval(context)[: self._n]
        if not SetFinitePositions(self._plant, self._plant_context, q):
            return  # a state not finite (stale over LCM): the last picture stands
        p = self._traced.Calc(self._plant_context).p_WF
        if not self._trace or np.linalg.norm(p - self._trace[-1]) > 2e-5:
            self._trace.append(p.copy())
            self._trace = self._trace[-self._trace_points :]
            if len(self._trace) > 1:
                self._meshcat.SetLine(
                    f"{ROOT}/trace", np.array(self._trace).T, 1.5, Rgba(1.0, 0.5, 0.0, 1.0)
                )
