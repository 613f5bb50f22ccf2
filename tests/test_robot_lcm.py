"""The robot over LCM (memq://): state in by joint name, commands out only when safe."""

import os

import numpy as np
import pytest
from drake import lcmt_robot_state
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vf_drake import FixtureError, Status, VirtualFixtureController
from vf_drake.cli import main
from vf_drake.diagram import BuildSimulation, MakeControlModel
from vf_drake.kinematics import joint_names
from vf_drake.robot_lcm import (
    COMMAND_CHANNEL,
    STATE_CHANNEL,
    AddLcmRobot,
    LcmRobot,
    LcmRobotCommandPublisher,
    LcmRobotStateReceiver,
    MakeRobotStateMessage,
)
from vf_drake.scenario import PLANT_MODES
from vf_drake.simulation import Kinematics, RunScenario

from mixed_arm import Q0
from scenario_tasks import checked_scenario, line_on_lcm
from tip_fixtures import PUSH, line_along_x

H = 1e-3


class RobotRig:
    """The controller behind AddLcmRobot, and a robot that publishes its state each period
    and goes exactly where the last command it received says (an ideal servo)."""

    def __init__(self, arm, tip, tip_kinematics, *, first_state=True):
        self.lcm = DrakeLcm("memq://")
        builder = DiagramBuilder()
        line = line_along_x(tip, tip_kinematics)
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
            self.first = self.robot.ReceiveFirstState(root)
            self.simulator.Initialize()

    def _Command(self, data):
        message = lcmt_robot_state.decode(data)
        assert list(message.joint_name) == self.names
        self.commands.append(np.array(message.joint_position))

    def publish(self, t, message=None):
        """Publishes the robot's state at ``t``, or ``message`` (a message, or raw bytes)."""
        message = message or MakeRobotStateMessage(self.names, self.q, t)
        data = message if isinstance(message, bytes) else message.encode()
        self.lcm.Publish(STATE_CHANNEL, data)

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

    def message(self) -> str:
        """The last tick's report's message."""
        return self.controller.GetOutputPort("status_report").Eval(self.context).message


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
    # The hold says why: the state is stale, for how long, and how often it had come.
    assert rig.message() == (
        "the measured joint positions are not finite: the robot state on 'VF_ROBOT_STATE' is "
        "stale: no new message for 50 ms (the timeout is 3 ms; the last two came 1 ms apart)"
    )
    assert rig.publisher.published <= sent + 3 and rig.publisher.withheld >= 40
    held = rig.q.copy()
    rig.run(0.2)
    assert rig.status() == Status.OK
    step = np.abs(rig.commands[-50] - held)
    assert np.all(step <= 2 * rig.controller.problem.joint_limits.rate * H)


@pytest.mark.parametrize(
    "spoil, why",
    [
        (
            lambda m: setattr(m, "joint_name", [*m.joint_name[:-1], "elbow"]),
            "'{6}' missing (it names '{0}', '{1}', ",  # a joint missing
        ),
        (
            lambda m: setattr(m, "joint_name", [m.joint_name[0], *m.joint_name[:-1]]),
            "malformed: '{0}' named twice",
        ),
        (
            # lcmgen encodes num_joints of each array: the last joint does not arrive.
            lambda m: setattr(m, "num_joints", m.num_joints - 1),
            "'{6}' missing (it names '{0}', '{1}', '{2}', '{3}', '{4}', '{5}')",
        ),
        (
            lambda m: setattr(m, "joint_position", [np.nan, *m.joint_position[1:]]),
            "not finite: '{0}' nan",
        ),
    ],
    ids=["missing_joint", "duplicate_name", "wrong_count", "nan"],
)
def test_a_bad_message_holds_and_sends_nothing_and_says_why(rig, spoil, why):
    def message(t):
        m = MakeRobotStateMessage(rig.names, rig.q, t)
        spoil(m)
        return m

    rig.run(0.05, message=message)
    assert rig.status() == Status.NON_FINITE
    said = "the measured joint positions are not finite: the robot state on 'VF_ROBOT_STATE': "
    assert rig.message().startswith(said + why.format(*rig.names)), rig.message()
    # The first tick read the good first state; every later one a bad message.
    assert rig.publisher.published == len(rig.commands) == 1 and rig.publisher.withheld == 49


@pytest.mark.parametrize(
    "junk",
    [lambda rig, t: b"\x00garbage", lambda rig, t: rig_state(rig, t)[:-5]],
    ids=["garbage", "truncated"],
)
def test_a_message_that_does_not_decode_goes_stale_and_holds_then_resumes(rig, junk):
    rig.run(0.1)
    rig.run(0.15, message=lambda t: junk(rig, t))  # Drake's own serializer raised here
    assert rig.status() == Status.NON_FINITE  # the last good state went stale
    rig.run(0.2)
    assert rig.status() == Status.OK


@pytest.mark.parametrize("drift", [False, True], ids=["glitch", "drift"])
def test_a_joint_read_out_of_range_is_never_commanded_there(rig, drift):
    """An encoder on the 0.4 m stage j2 that jumps to 10 m, or creeps out of the range too
    slowly to be a jump: before, the controller stepped from the reading and sent the robot
    49 commands near 10 m."""
    limits = rig.controller.problem.joint_limits
    margin = 0.1 * (limits.upper - limits.lower)
    creep = 2.5 * limits.rate[1]  # below the jump check's 3 × the rate limit
    rig.run(0.05)
    sent = len(rig.commands)
    start = rig.q[1]
    beyond = limits.upper[1] + margin[1] + 0.01
    until = 0.05 + (beyond - start) / creep if drift else 0.15

    def message(t):
        q = rig.q.copy()
        q[1] = start + creep * (t - 0.05) if drift else 10.0
        return MakeRobotStateMessage(rig.names, q, t)

    rig.run(until, message=message)
    # The jump holds until a reading agrees with where the robot was sent; the creep, once
    # beyond the range.
    assert rig.status() == (Status.STATE_OUT_OF_RANGE if drift else Status.STATE_JUMP)
    commands = np.array(rig.commands[sent:])
    assert np.all(commands <= limits.upper + margin) and np.all(commands >= limits.lower - margin)
    rig.run(until + 0.1)  # the reading is right again: the robot moves on
    assert rig.status() == Status.OK, rig.message()
    if drift:
        # Stepping from the creeping reading took the tip off the line: past the line's
        # capture (2 mm), the tick held where the robot had been sent, on the line
        # (FIXTURE_LOST); before, the commands had followed the creep 0.29 m along j2.
        reports = [r["reason"] for r in rig.controller.first_reports(rig.context)]
        assert "fixture_lost" in reports
        assert np.ptp(commands[:, 1]) < 3e-3  # m


def rig_state(rig, t) -> bytes:
    return MakeRobotStateMessage(rig.names, rig.q, t).encode()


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
    root = bare.simulator.get_mutable_context()
    with pytest.raises(FixtureError) as error:
        bare.robot.ReceiveFirstState(root, 0.05)
    assert str(error.value) == (
        "no good robot state on 'VF_ROBOT_STATE' at LCM memq:// within 0.05 s: none came (is "
        "the robot's driver running, on this URL and channel?)"
    )
    # A robot that answers, wrongly: the error says what is wrong with what came.
    bare.publish(0.0, MakeRobotStateMessage(bare.names[:-1], Q0[:-1], 0.0))
    with pytest.raises(FixtureError, match=f"the last one: '{bare.names[-1]}' missing"):
        bare.robot.ReceiveFirstState(root, 0.05)
    with pytest.raises(FixtureError, match="initial robot state is not finite"):
        bare.simulator.Initialize()


def test_bad_settings_are_refused(arm):
    with pytest.raises(FixtureError, match="the robot state's timeout must be finite and > 0"):
        LcmRobotStateReceiver(joint_names(arm), period=H, timeout=0.0)


def _tip(arm, tip, q):
    from vf_drake import TaskFrameEvaluator

    context = arm.CreateDefaultContext()
    arm.SetPositions(context, q)
    return TaskFrameEvaluator(arm, tip).Calc(context).p_WF


# ------------------------------------------------------------- a scenario on a robot over LCM

LCM_SCENARIO = line_on_lcm(duration=0.05, first_state_timeout=0.05)


def _lcm_scenario():
    return checked_scenario(LCM_SCENARIO)


def test_a_scenario_drives_a_robot_over_lcm():
    """The scenario's controller, task and input (the scripted hand), with the robot on LCM:
    every tick's command goes out and the tip follows the line."""
    sim = BuildSimulation(_lcm_scenario())
    assert sim.sim_plant is None and sim.hardware is not None
    assert sim.controller.wall_clock  # a real robot's loop runs against the wall clock
    sim.controller.wall_clock = False  # stepped by hand here, not at real time
    robot = sim.hardware
    lcm = robot.lcm
    names = joint_names(sim.model.plant)
    q = sim.model.q0.copy()
    commands = []
    lcm.Subscribe(COMMAND_CHANNEL, lambda d: commands.append(lcmt_robot_state.decode(d)))
    simulator = Simulator(sim.diagram)
    context = simulator.get_mutable_context()
    lcm.Publish(STATE_CHANNEL, MakeRobotStateMessage(names, q, 0.0).encode())
    robot.ReceiveFirstState(context)
    simulator.Initialize()
    for k in range(100):
        simulator.AdvanceTo((k + 0.5) * H)
        lcm.HandleSubscriptions(0)
        if commands:
            q = np.array(commands[-1].joint_position)
        lcm.Publish(STATE_CHANNEL, MakeRobotStateMessage(names, q, (k + 0.5) * H).encode())
        simulator.AdvanceTo((k + 1) * H)
    controller = sim.controller.GetMyContextFromRoot(context)
    assert Status(int(sim.controller.GetOutputPort("status").Eval(controller)[0])) == Status.OK
    assert robot.publisher.withheld == 0 and len(commands) >= 99
    kinematics = Kinematics(sim.model.plant)
    tip = sim.model.task_frames["tool_tip"]
    moved = kinematics(tip, q).p_WF - kinematics(tip, sim.model.q0).p_WF
    assert moved[0] == pytest.approx(0.004 * 0.1, rel=0.1)
    assert np.hypot(*moved[1:]) <= 1e-4 + 1e-9


def test_a_run_starts_from_the_robot_and_holds_when_it_goes_quiet(monkeypatch):
    """One state message, then silence: the run starts from it, sends a few commands, holds
    (NON_FINITE) once the state is stale, and still logs every tick and its metrics."""
    scenario = _lcm_scenario()
    model = MakeControlModel(scenario)
    first = MakeRobotStateMessage(joint_names(model.plant), model.q0, 0.0)
    receive = LcmRobot.ReceiveFirstState

    def robot_says_hello(self, context, timeout):
        self.lcm.Publish(STATE_CHANNEL, first.encode())  # the robot's one message
        return receive(self, context, timeout)

    monkeypatch.setattr(LcmRobot, "ReceiveFirstState", robot_says_hello)
    result = RunScenario(scenario, progress=False)
    log = result.logs[0]
    assert log.ticks >= 50
    codes = log.status[:, 0].astype(int)
    assert codes[0] == Status.OK and codes[-1] == Status.NON_FINITE
    assert np.isnan(log.q[-1]).all() and np.isfinite(log.q[0]).all()
    assert 1 <= result.simulations[0].hardware.publisher.published <= 5
    assert result.wall_time[0] >= 0.05  # paced at real time
    assert result.metrics["status_counts"]["non_finite"] >= 40  # the holds are reported


def test_without_a_robot_the_run_stops_with_one_line(capsys, tmp_path):
    path = tmp_path / "on_hardware.yaml"
    url = f"udpm://239.255.76.67:{7700 + os.getpid() % 250}?ttl=0"  # memq:// is refused
    path.write_text(line_on_lcm(duration=0.05, first_state_timeout=0.05, lcm_url=url))
    assert main(["simulate", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"no good robot state on 'VF_ROBOT_STATE' at LCM {url} " in err


def test_the_cli_offers_every_plant_mode():
    from vf_drake.cli import _parser

    choices = next(
        a.choices
        for a in _parser()._subparsers._group_actions[0].choices["simulate"]._actions
        if "--plant" in a.option_strings
    )
    assert tuple(choices) == PLANT_MODES
