"""TaskFrame kinematics: pose, axis and Jacobian against finite differences."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from vf_drake import FixtureError, ModelError, TaskFrame, TaskFrameEvaluator

from mixed_arm import Q0, make_two_mixed_arms, mixed_arm_sdf

FRAMES = [
    TaskFrame("tip", "tool"),
    TaskFrame(
        "offset",
        "link5",
        RigidTransform(RollPitchYaw(0.3, -0.2, 0.5), [0.03, -0.02, 0.07]),
        axis_F=(1.0, 1.0, 0.0),
    ),
    TaskFrame("body_frame", "link3", axis_F=(0.0, 1.0, 0.0)),
]


def _kinematics(plant, frame, q):
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return TaskFrameEvaluator(plant, frame).Calc(context)


@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: f.name)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jacobian_matches_finite_differences(arm, frame, seed):
    rng = np.random.default_rng(seed)
    q = Q0 + rng.uniform(-0.3, 0.3, 7) * np.array([1, 0.1, 1, 1, 0.1, 1, 1])
    k = _kinematics(arm, frame, q)
    step = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = step
        plus = _kinematics(arm, frame, q + dq)
        minus = _kinematics(arm, frame, q - dq)
        v_fd = (plus.p_WF - minus.p_WF) / (2 * step)
        np.testing.assert_allclose(k.J_WF[3:, j], v_fd, atol=1e-7)
        # The angular rows: dR/dq_j = [ω_j]× R.
        dR = (plus.R_WF - minus.R_WF) / (2 * step)
        W = dR @ k.R_WF.T
        omega_fd = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(k.J_WF[:3, j], omega_fd, atol=1e-7)
        axis_fd = (plus.axis_W - minus.axis_W) / (2 * step)
        np.testing.assert_allclose(np.cross(k.J_WF[:3, j], k.axis_W), axis_fd, atol=1e-7)


@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: f.name)
def test_pose_alone_is_calc_without_the_jacobian(arm, frame):
    context = arm.CreateDefaultContext()
    arm.SetPositions(context, Q0 + 0.1)
    evaluator = TaskFrameEvaluator(arm, frame)
    full, pose = evaluator.Calc(context), evaluator.CalcPose(context)
    assert pose.J_WF is None and full.J_WF.shape == (6, 7)
    for name in ("p_WF", "R_WF", "axis_W"):
        np.testing.assert_array_equal(getattr(pose, name), getattr(full, name))


def test_prismatic_and_revolute_columns_differ_in_kind(arm):
    k = _kinematics(arm, FRAMES[0], Q0)
    # Prismatic joints (j2, j5) do not rotate the frame; revolute ones do.
    np.testing.assert_allclose(k.J_WF[:3, [1, 4]], 0.0, atol=1e-12)
    assert np.all(np.linalg.norm(k.J_WF[:3, [0, 2, 3, 5, 6]], axis=0) > 0.99)


def test_axis_is_unit_and_expressed_in_world(arm):
    frame = FRAMES[1]
    k = _kinematics(arm, frame, Q0)
    assert np.isclose(np.linalg.norm(k.axis_W), 1.0)
    np.testing.assert_allclose(k.axis_W, k.R_WF @ np.array([1, 1, 0]) / np.sqrt(2), atol=1e-12)


def test_offset_pose_composes_with_parent_frame(arm):
    X_PF = RigidTransform([0.0, 0.0, 0.05])
    base = _kinematics(arm, TaskFrame("a", "tool"), Q0)
    moved = _kinematics(arm, TaskFrame("b", "tool", X_PF), Q0)
    np.testing.assert_allclose(moved.p_WF, base.p_WF + 0.05 * base.R_WF[:, 2], atol=1e-12)


def test_unknown_frame_lists_valid_choices(arm):
    with pytest.raises(ModelError, match=r"no body or frame named 'nope'.*'tool'"):
        TaskFrameEvaluator(arm, TaskFrame("x", "nope"))


def test_unknown_model_instance_is_named(arm):
    with pytest.raises(ModelError, match=r"no model instance 'ghost'.*'mixed_arm'"):
        TaskFrameEvaluator(arm, TaskFrame("x", "tool", model_instance="ghost"))


def test_a_frame_of_another_model_names_the_models_that_have_it():
    """It had said "no body or frame named 'tool' in the plant", listing 'tool'."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(mixed_arm_sdf(), "sdf")
    Parser(plant).AddModelsFromString('<robot name="phantom"><link name="block"/></robot>', "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("block"))
    plant.Finalize()
    with pytest.raises(ModelError) as info:
        TaskFrameEvaluator(plant, TaskFrame("x", "tool", model_instance="phantom"))
    assert str(info.value) == (
        "no body or frame named 'tool' in model 'phantom'; it is in 'mixed_arm'"
    )
    with pytest.raises(ModelError, match=r"^no body or frame named 'tool' in model 'phantom'"):
        TaskFrameEvaluator(plant, TaskFrame("x", "phantom::tool"))


def test_zero_axis_is_refused():
    with pytest.raises(FixtureError, match="axis_F must be a finite, non-zero vector"):
        TaskFrame("x", "tool", axis_F=(0.0, 0.0, 0.0))


def test_a_frame_in_several_models_is_named_with_its_model():
    plant = make_two_mixed_arms()
    with pytest.raises(ModelError) as info:
        TaskFrameEvaluator(plant, TaskFrame("x", "tool"))
    assert str(info.value) == (
        "a frame named 'tool' is in several models; name one: 'left::tool' or 'right::tool'"
    )
    q = np.concatenate((Q0, Q0))
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    right = TaskFrameEvaluator(plant, TaskFrame("x", "right::tool")).CalcPose(context)
    expected = plant.GetFrameByName("tool", plant.GetModelInstanceByName("right"))
    np.testing.assert_allclose(right.p_WF, expected.CalcPoseInWorld(context).translation())


_BALL_WRIST = """<robot name="wristy">
  <link name="base"/><link name="l1"><inertial><mass value="1"/>
  <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="1"/>
  <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="1" effort="10"/></joint>
  <drake:joint name="wrist" type="ball"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.3"/></drake:joint>
</robot>"""


def test_a_joint_whose_position_rates_are_not_its_velocities_is_refused_by_name():
    """A ball joint has 3 positions and 3 velocities, but its q̇ are RPY rates, not its
    angular velocity: stepped along the Jacobian in v, the review's pivot walked 8 mm out with
    every tick OK."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from vf_drake import FollowInput, VirtualFixtureProblem

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(_BALL_WRIST, "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    assert plant.num_positions() == plant.num_velocities() == 4
    with pytest.raises(ModelError, match=r"joint 'wristy::wrist' is of type 'ball_rpy'"):
        VirtualFixtureProblem(plant, [FollowInput("free", TaskFrame("tip", "l2"))])


def test_task_frames_alike_are_equal_and_hash_alike():
    # pydrake's RigidTransform compares by identity: two frames alike had been "different".
    X_PF = RigidTransform([0.0, 0.0, 0.01])
    a = TaskFrame("tip", "tool", RigidTransform([0.0, 0.0, 0.01]), model_instance="arm")
    b = TaskFrame("tip", "tool", X_PF, model_instance="arm")
    assert a == b and hash(a) == hash(b)
    assert a != TaskFrame("tip", "tool", RigidTransform([0.0, 0.0, 0.02]), model_instance="arm")
    assert a != TaskFrame("tip", "tool", X_PF, axis_F=(1.0, 0.0, 0.0), model_instance="arm")


def test_joints_two_models_share_are_named_with_their_model(arm):
    """Two copies of one arm: a rate limit for 'j1' had set the left arm's alone, silently;
    'right::j1' was refused among eight unscoped names; a hold named "joint 'j2'"."""
    from vf_drake import FixtureError, FollowInput, JointLimits, Status, VirtualFixtureProblem
    from vf_drake.kinematics import joint_names

    assert joint_names(arm) == [f"j{i}" for i in range(1, 8)]  # unique: plain names
    assert joint_names(arm, scoped=True)[0] == "mixed_arm::j1"
    plant = make_two_mixed_arms()
    names = joint_names(plant)
    assert names[:2] == ["left::j1", "left::j2"] and names[7:9] == ["right::j1", "right::j2"]
    limits = JointLimits.FromPlant(plant, rates={"right::j1": 0.01})
    assert limits.rate[7] == 0.01 and np.count_nonzero(limits.rate == 0.01) == 1
    with pytest.raises(FixtureError) as info:
        JointLimits.FromPlant(plant, rates={"j1": 0.01})
    assert str(info.value) == (
        "joint limits: cannot set a rate limit: joint 'j1' is in several models; name one: "
        "'left::j1' or 'right::j1'"
    )
    assert JointLimits.FromPlant(arm, rates={"mixed_arm::j3": 0.01}).rate[2] == 0.01
    problem = VirtualFixtureProblem(plant, [FollowInput("free", TaskFrame("t", "left::tool"))])
    q = np.concatenate((Q0, Q0))
    q[8] = 1.0  # right::j2, a prismatic joint with limits [-0.1, 0.3]
    report = problem.Solve(q, np.zeros(6), 1e-3).report
    assert report.status == Status.STATE_OUT_OF_RANGE
    assert report.message.startswith("joint 'right::j2' reads 1")


def test_a_plant_with_no_joints_is_refused():
    """A weld-only plant had built, then failed in the program with numpy's "zero-size array
    to reduction operation minimum"."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from vf_drake import StayOnPoint, VirtualFixtureProblem

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(
        '<robot name="welded"><link name="base"/><link name="tool"/><joint name="f" '
        'type="fixed"><parent link="base"/><child link="tool"/></joint></robot>',
        "urdf",
    )
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    with pytest.raises(ModelError, match=r"^the controlled plant has no joints to control"):
        VirtualFixtureProblem(plant, [StayOnPoint("p", TaskFrame("tip", "tool"), [0, 0, 0])])
