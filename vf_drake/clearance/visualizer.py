"""The closest points of the keep-clear fixtures, drawn in Meshcat as the robot moves.

For each :class:`~vf_drake.fixtures.keep_clear.KeepClear` fixture of the task (and of the
scenario's ``keep_clear:`` list), every publish draws, under ``/clearance/<fixture>``:

* ``near`` — a segment between the witness points of each pair within the influence distance
  (amber);
* ``inside`` — the same for pairs closer than d_min (red);
* ``closest`` — a small sphere on the robot's witness point of the closest pair.

The pairs are the fixture's own query (:meth:`KeepClear.ClosestPairs`) on a context of the
controller's model at the robot's state, so the view shows what the fixture sees.
"""

import numpy as np
from pydrake.geometry import Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from vf_drake.fixtures.keep_clear import KeepClear

ROOT = "/clearance"
NEAR_RGBA = Rgba(1.0, 0.65, 0.0, 1.0)
INSIDE_RGBA = Rgba(0.9, 0.05, 0.05, 1.0)
CLOSEST_RGBA = Rgba(1.0, 0.9, 0.1, 1.0)


class ClearanceVisualizer(LeafSystem):
    """Draws the keep-clear fixtures' closest pairs in Meshcat.

    .. pydrake_system::

        name: ClearanceVisualizer
        input_ports:
        - robot_state

    Args:
        meshcat: The Meshcat to draw in.
        fixtures: The :class:`KeepClear` fixtures.
        diagram: The controller's model Diagram (plant + SceneGraph); this system owns a
            context of it.
        plant: The plant in it.
        period: Redraw period (s).
    """

    def __init__(self, meshcat, fixtures, diagram, plant, *, period: float = 1 / 30):
        super().__init__()
        self._meshcat = meshcat
        self._fixtures = list(fixtures)
        self._plant = plant
        self._root = diagram.CreateDefaultContext()
        self._context = plant.GetMyMutableContextFromRoot(self._root)
        self._n = plant.num_positions()
        self._state = self.DeclareVectorInputPort("robot_state", 2 * self._n)
        self.DeclareInitializationPublishEvent(self._Draw)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._Draw)
        self.DeclareForcedPublishEvent(self._Draw)
        for fixture in self._fixtures:
            path = f"{ROOT}/{fixture.name}/closest"
            meshcat.SetObject(path, Sphere(4e-4), CLOSEST_RGBA)
            meshcat.SetProperty(path, "visible", False)

    def _Draw(self, context) -> None:
        q = self._state.Eval(context)[: self._n]
        self._plant.SetPositions(self._context, q)
        for fixture in self._fixtures:
            pairs = fixture.ClosestPairs(self._context)
            base = f"{ROOT}/{fixture.name}"
            inside = [p for p in pairs if p.distance < fixture.min_distance]
            near = [p for p in pairs if p.distance >= fixture.min_distance]
            self._Segments(f"{base}/inside", inside, INSIDE_RGBA)
            self._Segments(f"{base}/near", near, NEAR_RGBA)
            if pairs:
                self._meshcat.SetTransform(f"{base}/closest", RigidTransform(pairs[0].p_WR))
            self._meshcat.SetProperty(f"{base}/closest", "visible", bool(pairs))

    def _Segments(self, path: str, pairs, rgba) -> None:
        if not pairs:
            self._meshcat.SetProperty(path, "visible", False)
            return
        start = np.array([p.p_WR for p in pairs]).T
        end = np.array([p.p_WF for p in pairs]).T
        self._meshcat.SetLineSegments(path, start, end, 2.0, rgba)
        self._meshcat.SetProperty(path, "visible", True)


def AddClearanceVisualizer(builder, meshcat, phases, model, robot_state):
    """Adds a :class:`ClearanceVisualizer` for the phases' keep-clear fixtures, if any.

    Args:
        builder: The DiagramBuilder.
        meshcat: The Meshcat.
        phases: The task's phases (with the scenario's keep_clear fixtures).
        model: The :class:`~vf_drake.diagram.ControlModel`.
        robot_state: The output port of the robot's [q; v].

    Returns:
        The system, or None if no phase has a keep-clear fixture.
    """
    fixtures = {}
    for phase in phases:
        for fixture in phase.fixtures:
            if isinstance(fixture, KeepClear):
                fixtures[fixture.name] = fixture
    if not fixtures:
        return None
    view = builder.AddNamedSystem(
        "clearance_visualizer",
        ClearanceVisualizer(meshcat, fixtures.values(), model.diagram, model.plant),
    )
    builder.Connect(robot_state, view.GetInputPort("robot_state"))
    return view
