"""The robot over LCM (memq://): state in by joint name, commands out only when safe."""

import numpy as np
import pytest
from drake import lcmt_robot_state
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vf_drake import FixtureError, MoveAlongLine, Status, VirtualFixtureController
from vf_drake.kinematics import joint_names
from vf_drake.robot_lcm import (
    COMMAND_CHANNEL,
    STATE_CHANNEL,
    AddLcmRobot,
    LcmRobotCommandPublisher,
    LcmRobotStateReceiver,
    MakeRobotStateMessage,
)

from mixed_arm import Q0

H = 1e-3
PUSH = np.r_[0, 0, 0, 0.004, 0.001, 0]  # 4 mm/s along the line, 1 mm/s across it


class RobotRig:
    """The controller behind AddLcmRobot, and a robot that publishes its state each period
    and goes exactly where the last command it received says (an ideal servo)."""

    def __init__(self, arm, tip, tip_kinematics, *, first_state=True):
        self.lcm = DrakeLcm("memq://")
        builder = DiagramBuilder()
        line = MoveAlongLine("line", tip, ([*tip_kinematics.p_WF], [1.0, 0.0, 0.0]))
        self.controller = builder.AddSystem(
            VirtualFixtureController(arm, [line], control_period=H)
        )
        user = builder.AddSystem(ConstantVectorSource(PUSH))
        builder.Connect(user.get_output_port(), self.controller.GetInputPort("user_input"))
        self.robot = AddLcmRobot(builder, self.controller, self.lcm)
        self.receiver, self.publisher = self.robot.receiver, self.robot.publisher
        self.simulator = Simulator(builder.Build())
        root = self.simulator.get_mutable_context()
        self.context = self.controller.GetMyContextFromRoot(root)
        self.names = joint_names(arm)
        self.q = Q0.copy()
        self.commands = []
        self.lcm.Subscribe(COMMAND_CHANNEL, self._Command)
        if first_state:
            self.publish(0.0)  # the controller's first command is the robot's first state
            self.first = self.robot.ReceiveFirstState(self.lcm, root)
            self.simulator.Initialize()

    def _Command(self, data):
        message = lcmt_robot_state.decode(data)
        assert list(message.joint_name) == self.names
        self.commands.append(np.array(message.joint_position))

    def publish(self, t, message=None):
        message = message or MakeRobotStateMessage(self.names, self.q, t)
        self.lcm.Publish(STATE_CHANNEL, message.encode())

    def run(self, until, *, publish=True, message=None):
        """Steps one period at a time: half way to the next tick the robot takes the last
        command it received and publishes its state, which the tick then reads."""
        t = self.simulator.get_context().get_time()
        while t < until - 1e-12:
            self.simulator.AdvanceTo(t + 0.5 * H)
            self.lcm.HandleSubscriptions(0)
            if self.commands:
                self.q = self.commands[-1].copy()
            if publish:
                self.publish(t + 0.5 * H, message(t) if message else None)
            t += H
            self.simulator.AdvanceTo(t)

    def status(self) -> Status:
        return Status(int(self.controller.GetOutputPort("status").Eval(self.context)[0]))


@pytest.fixture
def rig(arm, tip, tip_kinematics):
    return RobotRig(arm, tip, tip_kinematics)


def test_the_robot_follows_the_fixture_over_lcm(rig, arm, tip):
    rig.run(0.2)
    assert rig.status() == Status.OK
    assert rig.publisher.withheld == 0 and rig.publisher.published == len(rig.commands) >= 199
    p0 = _tip(arm, tip, Q0)
    p = _tip(arm, tip, rig.q)
    assert p[0] - p0[0] == pytest.approx(0.004 * 0.2, rel=0.05)  # along the line
    assert np.hypot(*(p - p0)[1:]) <= 1e-4 + 1e-9  # within ε₃ across it


def test_joints_are_matched_by_name(arm, tip, tip_kinematics):
    straight = RobotRig(arm, tip, tip_kinematics)
    straight.run(0.05)
    shuffled = RobotRig(arm, tip, tip_kinematics)
    order = np.random.default_rng(0).permutation(len(shuffled.names))

    def message(t):
        names = [shuffled.names[i] for i in order] + ["gripper"]  # an extra joint is ignored
        return MakeRobotStateMessage(names, [*shuffled.q[order], 0.3], t)

    shuffled.run(0.05, message=message)
    np.testing.assert_array_equal(np.array(shuffled.commands), np.array(straight.commands))


def test_a_stale_state_holds_and_sends_nothing_then_resumes_without_a_jump(rig):
    rig.run(0.1)
    sent = rig.publisher.published
    rig.run(0.102, publish=False)  # within the 3-period timeout
    assert rig.status() == Status.OK
    rig.run(0.15, publish=False)
    assert rig.status() == Status.NON_FINITE
    assert rig.publisher.published <= sent + 3 and rig.publisher.withheld >= 40
    held = rig.q.copy()
    rig.run(0.2)
    assert rig.status() == Status.OK
    step = np.abs(rig.commands[-50] - held)
    assert np.all(step <= 2 * rig.controller.problem.joint_limits.rate * H)


@pytest.mark.parametrize(
    "spoil",
    [
        lambda m: setattr(m, "joint_name", [*m.joint_name[:-1], "elbow"]),  # a joint missing
        lambda m: setattr(m, "joint_name", [m.joint_name[0], *m.joint_name[:-1]]),  # twice
        lambda m: setattr(m, "num_joints", m.num_joints - 1),  # counts disagree
        lambda m: setattr(m, "joint_position", [np.nan, *m.joint_position[1:]]),
    ],
    ids=["missing_joint", "duplicate_name", "wrong_count", "nan"],
)
def test_a_bad_message_holds_and_sends_nothing(rig, spoil):
    def message(t):
        m = MakeRobotStateMessage(rig.names, rig.q, t)
        spoil(m)
        return m

    rig.run(0.05, message=message)
    assert rig.status() == Status.NON_FINITE
    # The first tick read the good first state; every later one a bad message.
    assert rig.publisher.published == len(rig.commands) == 1 and rig.publisher.withheld == 49


def test_a_command_far_from_the_measured_robot_or_from_no_measurement_is_not_sent(arm):
    lcm = DrakeLcm("memq://")
    sent = []
    lcm.Subscribe(COMMAND_CHANNEL, lambda data: sent.append(lcmt_robot_state.decode(data)))
    names = joint_names(arm)
    publisher = LcmRobotCommandPublisher(lcm, COMMAND_CHANNEL, names, period=H, max_step=0.01)
    context = publisher.CreateDefaultContext()
    for command, q, ok in [
        (Q0 + 0.009, Q0, True),
        (Q0 + np.r_[0.011, np.zeros(6)], Q0, False),
        (Q0, np.full(7, np.nan), False),
        (np.r_[np.nan, Q0[1:]], Q0, False),
    ]:
        publisher.GetInputPort("joint_position_command").FixValue(context, command)
        publisher.GetInputPort("robot_state").FixValue(context, np.r_[q, np.zeros(7)])
        publisher.ForcedPublish(context)
        lcm.HandleSubscriptions(0)
        assert len(sent) == 1 and publisher.withheld == (0 if ok else publisher.withheld)
    assert publisher.published == 1 and publisher.withheld == 3
    np.testing.assert_array_equal(sent[0].joint_position, (Q0 + 0.009).astype(np.float32))
    assert list(sent[0].joint_name) == names


def test_the_first_state_is_awaited_and_without_one_nothing_starts(rig, arm, tip, tip_kinematics):
    np.testing.assert_array_equal(rig.first, Q0.astype(np.float32))  # the message's float32
    bare = RobotRig(arm, tip, tip_kinematics, first_state=False)
    with pytest.raises(
        FixtureError, match=r"no good robot state on 'VF_ROBOT_STATE' within 0\.05"
    ):
        bare.robot.ReceiveFirstState(bare.lcm, bare.simulator.get_mutable_context(), 0.05)
    with pytest.raises(FixtureError, match="initial robot state is not finite"):
        bare.simulator.Initialize()


def test_bad_settings_are_refused(arm):
    with pytest.raises(FixtureError, match="timeout must be finite and > 0"):
        LcmRobotStateReceiver(joint_names(arm), period=H, timeout=0.0)


def _tip(arm, tip, q):
    from vf_drake import TaskFrameEvaluator

    context = arm.CreateDefaultContext()
    arm.SetPositions(context, q)
    return TaskFrameEvaluator(arm, tip).Calc(context).p_WF
