"""MasterRobot: pose increments with scaling and clutch, from a trajectory and from LCM (memq)."""

import re
from dataclasses import replace

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.lcm import DrakeLcm
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from vf_drake.errors import ScenarioError
from vf_drake.inputs.config import MasterConfig
from vf_drake.inputs.master import (
    AddLcmMaster,
    MakeMasterMessage,
    MasterRobot,
    PoseFromVector,
    PoseVector,
    SimulatedMasterDevice,
)

H = 1e-3
V_M = np.array([0.02, -0.01, 0.005])  # master handle velocity (m/s)
W_M = 0.4  # master handle angular speed about z (rad/s)


def master_pose(t: float) -> RigidTransform:
    """The master handle moving at V_M and turning about z at W_M."""
    return RigidTransform(RotationMatrix.MakeZRotation(W_M * t), V_M * t)


def outputs(master, context):
    return (
        master.GetOutputPort("user_input").Eval(context).copy(),
        master.GetOutputPort("user_input_valid").Eval(context)[0],
    )


def fault(master, context) -> str:
    return master.GetOutputPort("user_input_fault").Eval(context)


def trajectory_master(config, clutch=None):
    """A MasterRobot driven by a TrajectorySource of poses (the simulated master device)."""
    times = np.linspace(0.0, 2.0, 201)
    poses = np.column_stack([PoseVector(master_pose(t)) for t in times])
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, poses)))
    master = builder.AddSystem(MasterRobot(config, period=H))
    builder.Connect(source.get_output_port(), master.GetInputPort("master_pose"))
    if clutch is not None:
        builder.AddSystem(clutch)
        builder.Connect(clutch.get_output_port(), master.GetInputPort("clutch"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    return simulator, master, master.GetMyContextFromRoot(simulator.get_context())


def test_pose_vector_round_trip():
    X = RigidTransform(RollPitchYaw(0.3, -0.2, 1.1), [0.1, 0.2, -0.3])
    assert PoseFromVector(PoseVector(X)).IsNearlyEqualTo(X, 1e-14)
    assert PoseFromVector([0.5, 0, 0, 0, 0, 0, 0]) is None  # not a unit quaternion
    assert PoseFromVector([1.0, 0, 0, 0, np.nan, 0, 0]) is None


def test_increments_are_scaled_into_the_slave_twist():
    config = MasterConfig(scale=0.2, angular_scale=0.5)
    simulator, master, context = trajectory_master(config)
    simulator.AdvanceTo(1.0)
    user, valid = outputs(master, context)
    assert valid == 1.0
    np.testing.assert_allclose(user, np.r_[0, 0, 0.5 * W_M, 0.2 * V_M], rtol=1e-6, atol=1e-9)


def test_master_base_orientation_reexpresses_the_increments():
    config = MasterConfig(scale=1.0, world_from_master_rpy=[0.0, 0.0, np.pi / 2])
    simulator, master, context = trajectory_master(config)
    simulator.AdvanceTo(1.0)
    user, _ = outputs(master, context)
    R_WB = RotationMatrix.MakeZRotation(np.pi / 2).matrix()
    np.testing.assert_allclose(user[3:], R_WB @ V_M, rtol=1e-6)
    np.testing.assert_allclose(user[:3], [0, 0, W_M], rtol=1e-6)


def test_clutch_released_holds_and_reengaging_does_not_jump():
    config = MasterConfig(scale=0.2)
    clutch = ConstantVectorSource([0.0])
    simulator, master, context = trajectory_master(config, clutch)
    root = simulator.get_mutable_context()
    simulator.AdvanceTo(0.5)
    user, valid = outputs(master, context)
    assert valid == 0.0
    assert fault(master, context) == "no master pose yet (the master's clutch is released)"
    np.testing.assert_array_equal(user, 0.0)
    # Engage: the first sample only re-anchors; the master moved 10 mm while released.
    clutch.get_mutable_source_value(clutch.GetMyMutableContextFromRoot(root)).SetFromVector([1.0])
    simulator.AdvanceTo(0.5 + 0.5 * H)  # the update at t = 0.5 anchors
    user, valid = outputs(master, context)
    assert valid == 1.0
    np.testing.assert_array_equal(user, 0.0)
    simulator.AdvanceTo(0.5 + 1.5 * H)
    np.testing.assert_allclose(outputs(master, context)[0][3:], 0.2 * V_M, rtol=1e-6)


def test_simulated_device_integrates_the_hand_twist():
    twist = np.r_[0.0, 0.0, W_M, V_M]
    builder = DiagramBuilder()
    hand = builder.AddSystem(ConstantVectorSource(twist))
    device = builder.AddSystem(SimulatedMasterDevice(period=H))
    builder.Connect(hand.get_output_port(), device.GetInputPort("master_twist"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(1.0 + 0.5 * H)
    pose = device.GetOutputPort("master_pose").Eval(
        device.GetMyContextFromRoot(simulator.get_context())
    )
    X = PoseFromVector(pose)
    np.testing.assert_allclose(X.translation(), V_M * 1.001, rtol=1e-9)
    angle = AngleAxis(X.rotation().matrix()).angle()
    np.testing.assert_allclose(angle, W_M * 1.001, rtol=1e-9)


class LcmRig:
    """A MasterRobot fed by LCM on memq://, and a master that publishes at 100 Hz."""

    def __init__(self, config=None):
        self.config = config or MasterConfig(
            source="lcm", lcm_url="memq://", scale=0.2, timeout=0.05
        )
        self.lcm = DrakeLcm("memq://")
        builder = DiagramBuilder()
        self.master = builder.AddSystem(MasterRobot(self.config, period=H))
        AddLcmMaster(builder, self.master, self.lcm)
        self.simulator = Simulator(builder.Build())
        self.context = self.master.GetMyContextFromRoot(self.simulator.get_context())
        self.simulator.Initialize()

    def publish(self, t, clutch=None, message=None):
        """Publishes the master's pose at ``t``, or ``message`` (a message, or raw bytes)."""
        message = message or MakeMasterMessage(master_pose(t), t, clutch)
        data = message if isinstance(message, bytes) else message.encode()
        self.lcm.Publish(self.config.channel, data)

    def run(self, until, *, publish=True, clutch=None, every=0.01):
        """Advances to ``until``, publishing the master's pose every ``every`` seconds."""
        t = self.simulator.get_context().get_time()
        while t < until - 1e-12:
            if publish:
                self.publish(t, clutch)
            t = min(t + every, until)
            self.simulator.AdvanceTo(t)
        return outputs(self.master, self.context)


def test_lcm_messages_drive_the_slave():
    rig = LcmRig()
    assert outputs(rig.master, rig.context)[1] == 0.0  # nothing received yet
    assert fault(rig.master, rig.context) == (
        "no master pose yet (no master message, or one of the wrong layout)"
    )
    user, valid = rig.run(0.5)
    assert valid == 1.0
    # Messages every 10 ms: the increment over the message interval, held between messages.
    np.testing.assert_allclose(user, np.r_[0, 0, W_M, 0.2 * V_M], rtol=1e-5)


def test_lcm_stale_input_is_invalid_and_resumes_without_a_jump():
    rig = LcmRig()
    rig.run(0.3)
    user, valid = rig.run(0.3 + 0.04, publish=False)  # within the 50 ms timeout
    assert valid == 1.0
    user, valid = rig.run(0.5, publish=False)
    assert valid == 0.0
    # The hold's report will say for how long (the last message came at 0.3 s).
    said = fault(rig.master, rig.context)
    assert re.fullmatch(r"no new master pose for 2\d\d ms \(timeout 50 ms\)", said), said
    np.testing.assert_array_equal(user, 0.0)
    # The master moved on while the link was down; the first message back re-anchors.
    rig.publish(0.5)  # 0.2 s of master motion since the last message
    rig.simulator.AdvanceTo(0.5 + 2 * H)
    user, valid = outputs(rig.master, rig.context)
    assert valid == 1.0
    np.testing.assert_array_equal(user, 0.0)
    user, valid = rig.run(0.8)
    assert valid == 1.0
    assert np.linalg.norm(user[3:]) < 10 * 0.2 * np.linalg.norm(V_M)  # no catch-up spike


def test_lcm_clutch_pedal():
    rig = LcmRig()
    assert rig.run(0.2, clutch=True)[1] == 1.0
    user, valid = rig.run(0.3, clutch=False)
    assert valid == 0.0
    np.testing.assert_array_equal(user, 0.0)
    assert rig.run(0.4, clutch=True)[1] == 1.0


def test_an_lcm_message_that_does_not_decode_goes_stale_then_resumes():
    rig = LcmRig()
    assert rig.run(0.3)[1] == 1.0
    for k in range(10):  # 100 ms of junk: Drake's own serializer raised on the first
        rig.publish(0.3, message=b"\x00junk")
        rig.simulator.AdvanceTo(0.3 + (k + 1) * 0.01)
    user, valid = outputs(rig.master, rig.context)
    assert valid == 0.0
    np.testing.assert_array_equal(user, 0.0)
    assert rig.run(0.6)[1] == 1.0


def test_lcm_message_with_the_wrong_layout_is_invalid():
    rig = LcmRig()
    message = MakeMasterMessage(master_pose(0.0), 0.0)
    message.coord = ["x", "y", "z", "qw", "qx", "qy", "qz"]
    for k in range(20):
        message.timestamp = k * 10_000
        rig.publish(0.0, message=message)
        rig.simulator.AdvanceTo((k + 1) * 0.01)
    user, valid = outputs(rig.master, rig.context)
    assert valid == 0.0
    np.testing.assert_array_equal(user, 0.0)


def test_bad_period_is_a_clear_error():
    with pytest.raises(ScenarioError) as e:
        MasterRobot(replace(MasterConfig()), period=-1.0)
    assert str(e.value) == "the master's period must be finite and > 0 s; got -1.0"
