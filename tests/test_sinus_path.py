"""Tests of the sinus phantom (its generator) and of the sinus path task and scenario."""

import importlib.util
import math

import numpy as np
import pytest
from pydrake.geometry import Convex, Role
from pydrake.multibody.plant import MultibodyPlant

from vf_drake.clearance.capsule_distance import (
    Polytope,
    PolytopeBatch,
    SegmentPolytopes,
    TransformPolytope,
)
from vf_drake.cli import ScenarioPath
from vf_drake.diagram import MakeControlModel
from vf_drake.errors import ScenarioError
from vf_drake.model_paths import MODELS_DIR, MakeParser
from vf_drake.scenario import CheckScenario, LoadScenario, LoadScenarioText
from vf_drake.simulation import RunScenario
from vf_drake.tasks import MakeTask, TaskContext

PHANTOMS = MODELS_DIR / "phantoms"
#: The straight tool's shaft: a capsule of radius 1.5 mm whose core runs from 1.5 mm to 88.5 mm
#: behind the tip along the tool axis.
SHAFT_RADIUS, SHAFT_CORE = 0.0015, (0.0015, 0.0885)


def generator():
    spec = importlib.util.spec_from_file_location("make_sinus", PHANTOMS / "make_sinus_phantom.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_phantom_is_what_its_generator_writes():
    files = generator().make_files()
    assert len(files) == 86  # the SDF, the visual mesh, 72 wall and 12 face pieces
    for relative, text in files.items():
        assert (PHANTOMS / relative).read_text() == text, relative
    committed = {p.name for p in (PHANTOMS / "sinus_passage").glob("*.obj")}
    assert committed == {r.split("/")[1] for r in files if r.endswith(".obj")}


def load_phantom():
    plant = MultibodyPlant(0.0)
    from pydrake.geometry import SceneGraph

    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    MakeParser(plant).AddModels(url="package://vf_drake/phantoms/sinus_passage.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("sinus_passage"))
    plant.Finalize()
    return plant, scene_graph


def test_phantom_has_convex_pieces_a_path_and_a_nostril():
    plant, scene_graph = load_phantom()
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName("sinus_passage")
    pieces = plant.GetCollisionGeometriesForBody(body)
    assert len(pieces) == 84
    assert all(isinstance(inspector.GetShape(g), Convex) for g in pieces)
    assert (
        len(inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), Role.kIllustration))
        == 1
    )
    context = plant.CreateDefaultContext()
    nostril = plant.GetFrameByName("nostril").CalcPoseInWorld(context)
    path = [plant.GetFrameByName(f"path_{i:02d}").CalcPoseInWorld(context) for i in range(16)]
    assert not plant.HasFrameNamed("path_16")
    points = np.array([X.translation() for X in path])
    # 4 mm to 64 mm along the centreline, evenly spaced, starting straight under the nostril.
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert steps == pytest.approx(np.full(15, 0.004), abs=2e-6)
    assert np.linalg.norm(points[0] - nostril.translation()) == pytest.approx(0.004, abs=1e-6)
    # Each frame's z is the tangent, into the passage (down at the start, bending toward +x).
    tangents = np.array([X.rotation().col(2) for X in path])
    chords = np.diff(points, axis=0) / steps[:, None]
    assert np.all(np.einsum("ij,ij->i", tangents[:-1], chords) > 0.999)
    assert tangents[0] @ [0, 0, -1] > 0.999
    bend = math.degrees(math.acos(tangents[0] @ tangents[-1]))
    assert 15 < bend < 20
    assert points[-1][0] - points[0][0] > 0.009  # 10 mm toward +x over the path
    # The link frame is the bottom centre: nothing below z = 0.
    assert nostril.translation()[:2] == pytest.approx([0, 0], abs=1e-12)


def wall_polytopes():
    """The phantom's pieces as polytopes in its link frame (m)."""
    plant, scene_graph = load_phantom()
    inspector = scene_graph.model_inspector()
    pieces = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("sinus_passage"))
    out = []
    for g in pieces:
        X = inspector.GetPoseInFrame(g)
        out.append(
            TransformPolytope(
                Polytope.FromShape(inspector.GetShape(g)), X.rotation().matrix(), X.translation()
            )
        )
    context = plant.CreateDefaultContext()
    nostril = plant.GetFrameByName("nostril").CalcPoseInWorld(context).translation()
    path = [
        plant.GetFrameByName(f"path_{i:02d}").CalcPoseInWorld(context).translation()
        for i in range(16)
    ]
    return PolytopeBatch.Stack(out), nostril, np.array(path)


def test_a_straight_shaft_through_the_nostril_reaches_every_path_point():
    """The geometry lets a straight rigid shaft reach along the path: aimed from the nostril's
    centre at each path point, the straight tool's shaft keeps ≥ 0.75 mm from every wall
    piece (d_min is 0.5 mm), and the tube is never wider than needed (≤ 6 mm)."""
    batch, nostril, path = wall_polytopes()
    clearances = []
    for p in path:
        axis = (p - nostril) / np.linalg.norm(p - nostril)
        a, b = p - SHAFT_CORE[1] * axis, p - SHAFT_CORE[0] * axis
        c = SegmentPolytopes(a, b, batch)
        assert not c.intersects.any()
        clearances.append(c.distance.min() - SHAFT_RADIUS)
    assert min(clearances) >= 0.75e-3
    assert max(clearances) <= 6e-3


SCENARIO = ScenarioPath("sinus_path")


def short_run(**task):
    """The sinus scenario, kinematic, 2.5 s, the hand levering the shaft hard (30°, 0.5 Hz)."""
    scenario = LoadScenario(SCENARIO, duration=2.5)
    scenario.plant.mode = "kinematic"
    scenario.task.sway_deg = 30.0
    scenario.task.sway_hz = 0.5
    for key, value in task.items():
        setattr(scenario.task, key, value)
    return RunScenario(scenario, trials=1)


def test_shaft_is_kept_clear_of_the_walls_while_the_tip_follows_the_path():
    result = short_run()
    errors, values = result.metrics["errors"], result.metrics["values"]
    assert result.metrics["status_counts"] == {}
    assert errors["penetration"]["max"] == 0.0
    assert values["clearance"]["mean"] >= 0.5 - 1e-4  # d_min, within 0.1 µm
    assert values["clearance"]["mean"] <= 0.6  # the walls were reached
    assert errors["tip_path_error"]["mean"] <= 0.01
    assert errors["tip_path_error"]["max"] <= 0.06  # ε₃ = 0.05 mm, first order
    assert values["wall_query_us"]["mean"] > 0
    assert errors["fixture.walls"]["max"] <= 1e-4  # mm: never more than 0.1 µm inside d_min
    log = result.logs[0]
    assert "walls" in log.meta["fixtures"]


def test_without_the_fixture_the_shaft_goes_into_the_walls():
    """The comparison run: the same hand, walls not enforced — the metric sees penetration."""
    result = short_run(keep_clear=False)
    assert result.metrics["errors"]["penetration"]["max"] > 0.3
    assert result.metrics["values"]["clearance"]["mean"] < -0.3
    assert "walls" not in result.logs[0].meta["fixtures"]


def build_task(text):
    scenario = LoadScenarioText(text)
    model = MakeControlModel(scenario)
    context = TaskContext(
        model.plant, model.q0, model.task_frames, scenario.surgeon, model.diagram
    )
    return MakeTask(scenario.task, context)


SCENE = """
robot: {model: package://vf_drake/steady_hand/steady_hand.sdf}
tool: {model: package://vf_drake/tools/straight_tool.sdf, body: tool}
phantoms:
  sinus:
    model: package://vf_drake/phantoms/sinus_passage.sdf
    pose: {translation: [%s, -2.27875699e-05, 0.2211256518]}
task_frames: [{name: tool_tip, frame: tool_tip}]
task: !SinusPathTask {%s}
"""


def test_task_builds_from_the_phantom_frames():
    task = build_task(SCENE % ("-3.99972611e-05", ""))
    assert task.curve.length == pytest.approx(0.060, abs=1e-4)
    assert [p.name for p in task.phases()] == ["follow_path", "hold_at_end"]
    assert [f.name for f in task.phases()[0].fixtures] == ["tip_on_path", "steer_shaft", "walls"]
    assert task.walls.forbidden_bodies == ["sinus_passage"]
    assert [v.name for v in task.visuals()] == ["path", "nostril", "path_end"]
    # Intent: along the path, and a turn of the shaft toward the nostril line.
    k = task.context.kinematics(task.tip)
    intent = task.intent(0.0, {"tool_tip": k}, 0)
    assert intent[3:] @ task.curve.tangent(0.0) == pytest.approx(0.005, rel=1e-3)


def test_task_errors_name_the_field():
    with pytest.raises(ScenarioError, match=r"tool tip starts 10 mm from the path"):
        build_task(SCENE % ("0.00996", ""))
    with pytest.raises(ScenarioError, match=r"the scene has 0 frames named 'centre_00'"):
        build_task(SCENE % ("-3.99972611e-05", "path_prefix: centre_"))
    with pytest.raises(
        ScenarioError, match=r"field 'task.entry_frame': no body or frame named 'nose'"
    ):
        build_task(SCENE % ("-3.99972611e-05", "entry_frame: nose"))
    with pytest.raises(
        ScenarioError, match=r"field 'task': fixture 'walls': forbidden_bodies: no body 'skull'"
    ):
        build_task(SCENE % ("-3.99972611e-05", "wall_bodies: [skull]"))
    bad = LoadScenarioText(SCENE % ("0", "min_distance: 0.002, influence_distance: 0.001"))
    with pytest.raises(ScenarioError, match=r"'task.influence_distance': must exceed task.min_"):
        CheckScenario(bad)


def test_metrics_measure_depth_into_the_walls():
    """``clearances`` gives the signed distance of the logged configurations: pushed 2 mm
    sideways with the tip deep in the passage, the shaft is inside the wall."""
    task = build_task(SCENE % ("-3.99972611e-05", ""))
    q_clear = np.zeros(7)
    q_in = np.array([0.0, 0.0, -0.02, 0.0, 0.0, 0.0, 0.02])
    q_in[0] = 0.008
    d = task.clearances(np.array([q_clear, q_in]))
    assert d[0] == pytest.approx(4.93e-3, abs=2e-4)
    assert d[1] < -1e-3
