"""Tests of the Meshcat view of the keep-clear fixtures' closest points."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.framework import DiagramBuilder

from vf_drake.clearance.visualizer import AddClearanceVisualizer, ClearanceVisualizer
from vf_drake.diagram import ControlModel
from vf_drake.fixtures import FollowInput, KeepClear
from vf_drake.kinematics import TaskFrame
from vf_drake.problem import Phase
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario

from clearance_scene import MakeClearanceScene


class RecordingMeshcat:
    """Records the calls the visualizer makes (the part of Meshcat's API it uses)."""

    def __init__(self):
        self.objects, self.transforms, self.visible, self.segments = {}, {}, {}, {}

    def SetObject(self, path, shape, rgba):
        self.objects[path] = shape

    def SetTransform(self, path, X):
        self.transforms[path] = X.translation().copy()

    def SetProperty(self, path, name, value):
        assert name == "visible"
        self.visible[path] = value

    def SetLineSegments(self, path, start, end, width, rgba):
        self.segments[path] = (np.array(start), np.array(end))


def draw(q, min_distance):
    diagram, plant, _ = MakeClearanceScene()
    walls = KeepClear("walls", plant, ["tool"], ["wall"], min_distance=min_distance)
    meshcat = RecordingMeshcat()
    view = ClearanceVisualizer(meshcat, [walls], diagram, plant)
    context = view.CreateDefaultContext()
    view.get_input_port().FixValue(context, np.r_[q, np.zeros(7)])
    view.ForcedPublish(context)
    return meshcat, walls, view


def test_pairs_near_the_wall_are_drawn_between_their_witnesses():
    meshcat, walls, view = draw(np.zeros(7), min_distance=1e-4)
    pairs = walls.ClosestPairs(view._context)
    assert pairs and all(p.distance >= 1e-4 for p in pairs)
    start, end = meshcat.segments["/clearance/walls/near"]
    np.testing.assert_allclose(start.T, [p.p_WR for p in pairs])
    np.testing.assert_allclose(end.T, [p.p_WF for p in pairs])
    assert meshcat.visible["/clearance/walls/near"] is True
    assert meshcat.visible["/clearance/walls/inside"] is False
    assert meshcat.visible["/clearance/walls/closest"] is True
    np.testing.assert_allclose(meshcat.transforms["/clearance/walls/closest"], pairs[0].p_WR)


def test_pairs_inside_d_min_are_drawn_apart_and_nothing_when_far():
    meshcat, _, _ = draw(np.zeros(7), min_distance=5e-4)  # 0.19 mm < d_min
    assert meshcat.visible["/clearance/walls/inside"] is True
    meshcat, _, _ = draw(np.array([-0.02, 0, 0, 0, 0, 0, 0]), min_distance=5e-4)
    assert not any(meshcat.visible.values())


def test_added_only_for_keep_clear_fixtures():
    diagram, plant, _ = MakeClearanceScene()
    model = ControlModel(plant, None, None, np.zeros(7), {}, diagram)
    tip = TaskFrame("tool_tip", "tool_tip")
    builder = DiagramBuilder()
    from pydrake.systems.primitives import ConstantVectorSource

    state = builder.AddSystem(ConstantVectorSource(np.zeros(14))).get_output_port()
    assert (
        AddClearanceVisualizer(builder, None, [Phase("p", [FollowInput("f", tip)])], model, state)
        is None
    )
    walls = KeepClear("walls", plant, ["tool"], ["wall"], min_distance=1e-4)
    phases = [Phase("a", [walls]), Phase("b", [FollowInput("f", tip), walls])]
    view = AddClearanceVisualizer(builder, RecordingMeshcat(), phases, model, state)
    assert view.get_name() == "clearance_visualizer"
    assert [f.name for f in view._fixtures] == ["walls"]


@pytest.mark.parametrize("scenario", ["sinus_path"])
def test_scenario_draws_the_phantom_and_the_closest_points(scenario):
    from vf_drake.cli import ScenarioPath

    meshcat = Meshcat()
    run = LoadScenario(ScenarioPath(scenario), duration=0.05)
    run.plant.mode = "kinematic"
    RunScenario(run, meshcat=meshcat)
    assert meshcat.HasPath("/drake/visualizer/sinus_passage")
    assert meshcat.HasPath("/clearance/walls/closest")
    assert meshcat.HasPath("/fixtures/path")
