"""Tests of the robot, tool and phantom models in ``models/``.

Every model is loaded the way the library loads it, through ``package://vf_drake/...``, into a
MultibodyPlant registered with a SceneGraph. Distances are in m, angles in rad.
"""

import importlib.util
import math

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Cylinder, Role, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from vf_drake.model_paths import MODELS_DIR, MakeParser

STEADY_HAND = "package://vf_drake/steady_hand/steady_hand.sdf"
STRAIGHT_TOOL = "package://vf_drake/tools/straight_tool.sdf"
NEEDLE_HOLDER = "package://vf_drake/tools/needle_holder.sdf"
SERIAL_ARM = "package://vf_drake/serial_arm/serial_arm.sdf"
FLAT_PLATE = "package://vf_drake/phantoms/flat_plate.sdf"
SKIN_BLOCK = "package://vf_drake/phantoms/skin_block.sdf"
TISSUE_PAD = "package://vf_drake/phantoms/tissue_pad.sdf"

#: url -> (model name, named frames it must have).
MODELS = {
    STEADY_HAND: ("steady_hand", ["base", "rcm", "tool_flange", "ft_sensor"]),
    STRAIGHT_TOOL: ("straight_tool", ["tool", "tool_tip", "tool_shaft"]),
    NEEDLE_HOLDER: (
        "needle_holder",
        ["needle_holder", "needle_center", "needle_plane_normal", "needle_tip"],
    ),
    SERIAL_ARM: ("serial_arm", ["base", "tool_flange", "ft_sensor"]),
    FLAT_PLATE: ("flat_plate", ["flat_plate", "surface"]),
    SKIN_BLOCK: ("skin_block", ["skin_block", "port"]),
    TISSUE_PAD: ("tissue_pad", ["tissue_pad", "surface", "entry", "exit"]),
}

#: The steady hand's joints in order: (name, type, lower, upper, velocity, effort).
STEADY_HAND_JOINTS = [
    ("stage_x", "prismatic", -0.05, 0.05, 0.05, 200.0),
    ("stage_y", "prismatic", -0.05, 0.05, 0.05, 200.0),
    ("stage_z", "prismatic", -0.05, 0.05, 0.05, 200.0),
    ("rcm_a", "revolute", -0.8, 0.8, 1.0, 20.0),
    ("rcm_b", "revolute", -0.8, 0.8, 1.0, 20.0),
    ("tool_roll", "revolute", -3.0, 3.0, 2.0, 5.0),
    ("tool_insertion", "prismatic", -0.03, 0.06, 0.05, 50.0),
]

#: The needle's radius: a 3/8 circle of arc length 30 mm.
NEEDLE_RADIUS = 0.030 / (0.75 * math.pi)


def make_plant(*urls, time_step=0.0, tool=None):
    """Builds a diagram with the models at ``urls``; welds any robot's ``base`` to the world.

    ``tool`` names a tool url to weld to the (single) robot's ``tool_flange``.
    Returns (diagram, plant, scene_graph, {url: model instance}).
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    parser = MakeParser(plant)
    instances = {}
    for url in (*urls, *([tool] if tool else [])):
        (instances[url],) = parser.AddModels(url=url)
        if plant.HasFrameNamed("base", instances[url]):
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", instances[url]))
    if tool:
        robot = instances[urls[0]]
        tool_body = plant.GetBodyIndices(instances[tool])[0]
        plant.WeldFrames(
            plant.GetFrameByName("tool_flange", robot), plant.get_body(tool_body).body_frame()
        )
    plant.Finalize()
    return builder.Build(), plant, scene_graph, instances


def pose(plant, context, name, relative_to=None, instance=None):
    """Returns X_AF of the frame called ``name`` in frame ``relative_to`` (default world).

    ``instance`` is the model instance of both frames, needed where names are ambiguous.
    """

    def get(frame_name):
        if instance is None:
            return plant.GetFrameByName(frame_name)
        return plant.GetFrameByName(frame_name, instance)

    base = plant.world_frame() if relative_to is None else get(relative_to)
    return get(name).CalcPose(context, base)


def actuated_joints(plant, instance):
    """Returns the model instance's non-weld joints, in joint-index order."""
    joints = [plant.get_joint(i) for i in plant.GetJointIndices(instance)]
    return [j for j in joints if j.num_positions() > 0]


@pytest.mark.parametrize("url", MODELS)
def test_model_parses_with_named_frames_and_primitive_geometry(url):
    """Each model loads by package URL, finalizes, and has its frames and primitive geometry."""
    model_name, frame_names = MODELS[url]
    _, plant, scene_graph, instances = make_plant(url)
    instance = instances[url]
    assert plant.GetModelInstanceName(instance) == model_name
    for name in frame_names:
        assert plant.HasFrameNamed(name, instance), name
    inspector = scene_graph.model_inspector()
    for body_index in plant.GetBodyIndices(instance):
        body = plant.get_body(body_index)
        assert body.default_mass() > 0.0, body.name()
        assert plant.GetCollisionGeometriesForBody(body), body.name()
        frame_id = plant.GetBodyFrameIdOrThrow(body_index)
        visuals = inspector.GetGeometries(frame_id, Role.kIllustration)
        assert visuals, body.name()
        for geometry_id in visuals + plant.GetCollisionGeometriesForBody(body):
            assert isinstance(inspector.GetShape(geometry_id), Box | Cylinder | Sphere | Capsule)


def test_steady_hand_joints_limits_and_actuators():
    """The steady hand has exactly the 7 named joints, in order, each with limits and a motor."""
    _, plant, _, instances = make_plant(STEADY_HAND)
    instance = instances[STEADY_HAND]
    joints = actuated_joints(plant, instance)
    assert [j.name() for j in joints] == [row[0] for row in STEADY_HAND_JOINTS]
    assert plant.num_positions() == 7
    for joint, (name, jtype, lower, upper, velocity, _) in zip(
        joints, STEADY_HAND_JOINTS, strict=True
    ):
        assert joint.type_name() == jtype, name
        assert joint.position_lower_limits()[0] == pytest.approx(lower)
        assert joint.position_upper_limits()[0] == pytest.approx(upper)
        assert joint.velocity_upper_limits()[0] == pytest.approx(velocity)
        assert joint.default_damping_vector()[0] > 0.0, name
    assert plant.num_actuators() == 7
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices(instance)]
    assert [a.joint().name() for a in actuators] == [row[0] for row in STEADY_HAND_JOINTS]
    assert [a.effort_limit() for a in actuators] == [row[5] for row in STEADY_HAND_JOINTS]


def test_steady_hand_home_frames():
    """At q = 0: RCM 0.30 m above base, flange 0.15 m above the RCM with z (tool axis) down."""
    _, plant, _, _ = make_plant(STEADY_HAND)
    context = plant.CreateDefaultContext()
    X_WR = pose(plant, context, "rcm")
    X_WF = pose(plant, context, "tool_flange")
    np.testing.assert_allclose(X_WR.translation(), [0, 0, 0.30], atol=1e-12)
    np.testing.assert_allclose(X_WF.translation(), [0, 0, 0.45], atol=1e-12)
    np.testing.assert_allclose(X_WF.rotation().col(2), [0, 0, -1], atol=1e-12)
    X_FS = pose(plant, context, "ft_sensor", relative_to="tool_flange")
    assert X_FS.IsNearlyIdentity(1e-12)


def test_steady_hand_rcm_stays_on_tool_axis():
    """With the stage fixed, the RCM neither moves nor leaves the tool axis, for any q."""
    _, plant, _, instances = make_plant(STEADY_HAND)
    joints = actuated_joints(plant, instances[STEADY_HAND])
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = np.array(
            [
                rng.uniform(j.position_lower_limits()[0], j.position_upper_limits()[0])
                for j in joints
            ]
        )
        plant.SetPositions(context, np.concatenate([q[:3], np.zeros(4)]))
        p_WR_home = pose(plant, context, "rcm").translation()
        plant.SetPositions(context, q)
        p_WR = pose(plant, context, "rcm").translation()
        X_WF = pose(plant, context, "tool_flange")
        z_F = X_WF.rotation().col(2)
        p_FR = p_WR - X_WF.translation()
        np.testing.assert_allclose(p_WR, p_WR_home, atol=1e-12)
        np.testing.assert_allclose(p_WR - q[:3], [0, 0, 0.30], atol=1e-12)
        assert np.linalg.norm(np.cross(p_FR, z_F)) < 1e-9
        # The RCM is ahead of the flange along the axis by 0.15 m less the insertion.
        assert p_FR @ z_F == pytest.approx(0.15 - q[6], abs=1e-9)


@pytest.mark.parametrize("tool", [STRAIGHT_TOOL, NEEDLE_HOLDER])
def test_steady_hand_never_touches_itself_or_its_tool(tool):
    """Across the joint ranges, no robot link penetrates another or the mounted tool."""
    diagram, plant, scene_graph, _ = make_plant(STEADY_HAND, tool=tool)
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    scene_graph_context = scene_graph.GetMyContextFromRoot(context)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    rng = np.random.default_rng(3)
    for q in [lower, upper, *rng.uniform(lower, upper, size=(100, 7))]:
        plant.SetPositions(plant_context, q)
        query = scene_graph.get_query_output_port().Eval(scene_graph_context)
        assert query.ComputePointPairPenetration() == [], q


def test_straight_tool_tip_is_10_mm_below_rcm_at_home():
    """Welded to the flange, the straight tool's tip is 10 mm below the RCM at q = 0."""
    _, plant, _, _ = make_plant(STEADY_HAND, tool=STRAIGHT_TOOL)
    context = plant.CreateDefaultContext()
    p_WR = pose(plant, context, "rcm").translation()
    X_WT = pose(plant, context, "tool_tip")
    np.testing.assert_allclose(X_WT.translation() - p_WR, [0, 0, -0.010], atol=1e-12)
    np.testing.assert_allclose(X_WT.rotation().col(2), [0, 0, -1], atol=1e-12)
    p_WS = pose(plant, context, "tool_shaft").translation()
    np.testing.assert_allclose(p_WS - X_WT.translation(), [0, 0, 0.050], atol=1e-12)


def test_needle_tip_frame():
    """The needle tip is r from the centre, in the needle plane, its z along the tangent."""
    _, plant, _, _ = make_plant(STEADY_HAND, tool=NEEDLE_HOLDER)
    context = plant.CreateDefaultContext()
    X_WC = pose(plant, context, "needle_center")
    X_WT = pose(plant, context, "needle_tip")
    X_WN = pose(plant, context, "needle_plane_normal")
    assert X_WN.IsNearlyEqualTo(X_WC, 1e-12)
    p_WR = pose(plant, context, "rcm").translation()
    np.testing.assert_allclose(X_WC.translation() - p_WR, [0, 0, -0.010], atol=1e-12)
    normal_W = X_WC.rotation().col(2)
    np.testing.assert_allclose(normal_W, pose(plant, context, "tool_flange").rotation().col(2))
    radius_W = X_WT.translation() - X_WC.translation()
    assert np.linalg.norm(radius_W) == pytest.approx(NEEDLE_RADIUS, abs=1e-10)
    assert radius_W @ normal_W == pytest.approx(0.0, abs=1e-12)
    z_T = X_WT.rotation().col(2)
    assert z_T @ radius_W == pytest.approx(0.0, abs=1e-12)
    assert z_T @ normal_W == pytest.approx(0.0, abs=1e-12)
    # Travel direction of a positive rotation about the normal; x radial outward.
    np.testing.assert_allclose(z_T, np.cross(normal_W, radius_W) / NEEDLE_RADIUS, atol=1e-10)
    np.testing.assert_allclose(X_WT.rotation().col(0), radius_W / NEEDLE_RADIUS, atol=1e-10)


def test_needle_arc_geometry():
    """The needle is 16 capsules on the 3/8 arc from -135° to 0° in the needle plane."""
    _, plant, scene_graph, _ = make_plant(NEEDLE_HOLDER)
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName("needle_holder")
    X_BC = plant.GetFrameByName("needle_center").GetFixedPoseInBodyFrame()
    needle = [
        g for g in plant.GetCollisionGeometriesForBody(body) if "::needle_" in inspector.GetName(g)
    ]
    assert len(needle) == 16
    angles = []
    for geometry_id in needle:
        p_CG = X_BC.inverse() @ inspector.GetPoseInFrame(geometry_id).translation()
        assert p_CG[2] == pytest.approx(0.0, abs=1e-12)
        assert 0.99 * NEEDLE_RADIUS < np.linalg.norm(p_CG[:2]) <= NEEDLE_RADIUS
        angles.append(math.degrees(math.atan2(p_CG[1], p_CG[0])))
    assert -135.0 < min(angles) < -125.0
    assert -10.0 < max(angles) < 0.0


def test_needle_holder_sdf_matches_its_generator():
    """The committed needle_holder.sdf is what make_needle_holder.py writes."""
    script = MODELS_DIR / "tools" / "make_needle_holder.py"
    spec = importlib.util.spec_from_file_location("make_needle_holder", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.NEEDLE_RADIUS == pytest.approx(NEEDLE_RADIUS, rel=1e-15)
    assert (MODELS_DIR / "tools" / "needle_holder.sdf").read_text() == module.make_sdf()


def test_serial_arm_flange_height_and_actuators():
    """The iiwa-like arm's flange is 0.36 + 0.42 + 0.40 + 0.126 m above its base at q = 0."""
    _, plant, _, instances = make_plant(SERIAL_ARM)
    context = plant.CreateDefaultContext()
    X_WF = pose(plant, context, "tool_flange")
    np.testing.assert_allclose(X_WF.translation(), [0, 0, 0.36 + 0.42 + 0.40 + 0.126], atol=1e-12)
    np.testing.assert_allclose(X_WF.rotation().col(2), [0, 0, 1], atol=1e-12)
    assert pose(plant, context, "ft_sensor", relative_to="tool_flange").IsNearlyIdentity(1e-12)
    joints = actuated_joints(plant, instances[SERIAL_ARM])
    assert [j.name() for j in joints] == [f"joint_{i}" for i in range(1, 8)]
    assert all(j.type_name() == "revolute" for j in joints)
    axes = [j.revolute_axis() for j in joints]
    expected_axes = [[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]]
    np.testing.assert_allclose(axes, expected_axes)
    upper_deg = [math.degrees(j.position_upper_limits()[0]) for j in joints]
    np.testing.assert_allclose(upper_deg, [170, 120, 170, 120, 170, 120, 175])
    assert plant.num_actuators() == 7
    efforts = [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]
    assert efforts == [320, 320, 176, 176, 110, 40, 40]


def test_phantom_frames():
    """Phantom frames sit on the top faces; entry and exit are 13.5 mm apart across the wound."""
    _, plant, _, instances = make_plant(FLAT_PLATE, SKIN_BLOCK, TISSUE_PAD)
    context = plant.CreateDefaultContext()
    for url, frame, body, height in [
        (FLAT_PLATE, "surface", "flat_plate", 0.01),
        (SKIN_BLOCK, "port", "skin_block", 0.05),
        (TISSUE_PAD, "surface", "tissue_pad", 0.015),
    ]:
        X_BF = pose(plant, context, frame, relative_to=body, instance=instances[url])
        assert X_BF.IsNearlyEqualTo(RigidTransform([0, 0, height]), 1e-12), frame
    pad = instances[TISSUE_PAD]
    X_SE = pose(plant, context, "entry", relative_to="surface", instance=pad)
    X_SX = pose(plant, context, "exit", relative_to="surface", instance=pad)
    assert X_SE.IsNearlyEqualTo(RigidTransform([0, -0.00675, 0]), 1e-12)
    assert X_SX.IsNearlyEqualTo(RigidTransform([0, 0.00675, 0]), 1e-12)


def test_steady_hand_with_tool_holds_home_under_pd_and_gravity():
    """PD-controlled actuators hold the steady hand + tool at q0 for 0.2 s, gravity on."""
    diagram, plant, scene_graph, instances = make_plant(
        STEADY_HAND, tool=STRAIGHT_TOOL, time_step=1e-3
    )
    robot = instances[STEADY_HAND]
    # (p, d): prismatic in N/m and N·s/m, revolute in N·m/rad and N·m·s/rad.
    gains = {"prismatic": (2e5, 2e3), "revolute": (1e3, 20.0)}
    for index in plant.GetJointActuatorIndices(robot):
        actuator = plant.get_joint_actuator(index)
        p, d = gains[actuator.joint().type_name()]
        actuator.set_controller_gains(PdControllerGains(p=p, d=d))
    q0 = np.zeros(7)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.get_desired_state_input_port(robot).FixValue(plant_context, np.zeros(14))
    plant.get_actuation_input_port(robot).FixValue(plant_context, np.zeros(7))
    plant.SetPositions(plant_context, robot, q0)
    # No robot link or tool geometry touches another at home (self-collisions are filtered).
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    assert query.ComputePointPairPenetration() == []
    worst = 0.0
    for t in np.linspace(0.01, 0.2, 20):
        simulator.AdvanceTo(t)
        q = plant.GetPositions(plant_context, robot)
        assert np.all(np.isfinite(q)), t
        worst = max(worst, np.abs(q - q0).max())
    assert worst < 1e-3
    assert np.abs(plant.GetVelocities(plant_context, robot)).max() < 1e-2
