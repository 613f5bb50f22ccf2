"""The simulated robot behind LCM (robot_driver), and a controller driving it as hardware."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_robot_state
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, DiscreteTimeDelay, LogVectorOutput

from vf_drake import MoveAlongLine, TaskFrame, VirtualFixtureController
from vf_drake.cli import _parser, main
from vf_drake.diagram import BuildSimulation, MakeControlModel
from vf_drake.errors import FixtureError, ScenarioError
from vf_drake.metrics import ComputeMetrics
from vf_drake.robot_driver import (
    DRIVER_PLANT_MODES,
    REFUSALS,
    BuildRobotDriver,
    DriverSummary,
    LcmCommandServo,
    RobotStateEncoder,
    RunRobotDriver,
    StartRobotDriver,
    SummaryLine,
)
from vf_drake.robot_lcm import MakeRobotStateMessage
from vf_drake.safety import Status
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import Kinematics, RunScenario

from far_mass_arm import WriteFarMassArm
from scenario_tasks import LINE_SPEED, brief_trial, checked_scenario, line_on_lcm

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
H = 1e-3
NAMES = ["a", "b", "c"]
Q0 = np.array([0.1, -0.2, 0.3])

LINE_ON_LCM = line_on_lcm(duration=0.5, first_state_timeout=0.5)


def line_scenario(**plant):
    return checked_scenario(LINE_ON_LCM, **plant)


# ------------------------------------------------------------------ the driver's systems


class ServoRig:
    def __init__(self):
        self.servo = LcmCommandServo(NAMES, Q0, period=H)
        self.simulator = Simulator(self.servo)
        self.context = self.simulator.get_mutable_context()
        self.port = self.servo.GetInputPort("message")
        self.port.FixValue(self.context, lcmt_robot_state())
        self.simulator.Initialize()

    def command(self, names, q, t):
        self.port.FixValue(self.context, MakeRobotStateMessage(names, q, t))

    def set_point(self):
        return self.servo.GetOutputPort("set_point").Eval(self.context).copy()

    def commands(self):
        return self.servo.GetOutputPort("commands").Eval(self.context)[0]

    def refused(self):
        return dict(zip(REFUSALS, self.servo.GetOutputPort("refused").Eval(self.context)))


def test_the_servo_holds_its_start_then_follows_commands_by_name_at_their_rate():
    rig = ServoRig()
    rig.simulator.AdvanceTo(0.0105)
    np.testing.assert_array_equal(rig.set_point(), np.r_[Q0, 0.0, 0.0, 0.0])
    rig.command(["c", "a", "b"], [3.0, 1.0, 2.0], 0.010)  # any order: matched by name
    rig.simulator.AdvanceTo(0.0115)
    np.testing.assert_array_equal(rig.set_point()[:3], [1.0, 2.0, 3.0])
    rig.command(NAMES, [1.002, 2.0, 2.999], 0.012)  # 2 ms later
    rig.simulator.AdvanceTo(0.0125)
    np.testing.assert_allclose(rig.set_point(), [1.002, 2.0, 2.999, 1.0, 0.0, -0.5], atol=1e-9)
    assert rig.commands() == 2
    rig.simulator.AdvanceTo(0.0125 + 3 * H)  # no new command for more than two periods
    np.testing.assert_allclose(rig.set_point(), [1.002, 2.0, 2.999, 0.0, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize(
    "names, q, t",
    [
        (NAMES, [np.nan, 0.0, 0.0], 0.02),  # not finite
        (["a", "b"], [0.0, 0.0], 0.02),  # a joint missing
        (["a", "a", "b"], [0.0, 0.0, 0.0], 0.02),  # a name twice
        (NAMES, [9.0, 9.0, 9.0], 0.009),  # older than the last one taken
    ],
    ids=["nan", "missing_joint", "repeated_name", "older"],
)
def test_the_servo_ignores_a_bad_or_old_command(names, q, t):
    rig = ServoRig()
    rig.command(NAMES, [1.0, 2.0, 3.0], 0.010)
    rig.simulator.AdvanceTo(0.0005)  # taken at t = 0
    rig.command(names, q, t)
    rig.simulator.AdvanceTo(0.0015)  # read at 1 ms, commands still coming
    np.testing.assert_array_equal(rig.set_point()[:3], [1.0, 2.0, 3.0])
    assert rig.commands() == 1


def test_the_servo_counts_each_refused_command_once_by_its_reason():
    rig = ServoRig()
    rig.simulator.AdvanceTo(0.0035)  # the subscriber's default, no command yet: none refused
    assert set(rig.refused().values()) == {0.0}
    rig.command(NAMES, [1.0, 2.0, 3.0], 0.010)
    rig.simulator.AdvanceTo(0.0045)  # taken at 4 ms
    rig.command(NAMES, [9.0, 9.0, 9.0], 0.009)  # older than the last: ignored, not refused
    rig.simulator.AdvanceTo(0.0055)
    for names, q, t, last in [
        (NAMES, [np.nan, 0.0, 0.0], 0.011, 0.0085),  # read three times, counted once
        (["a", "b"], [0.0, 0.0], 0.012, 0.0095),
        (["a", "a", "b"], [0.0, 0.0, 0.0], 0.013, 0.0105),
        (NAMES, [0.0, np.inf, 0.0], 0.014, 0.0115),
    ]:
        rig.command(names, q, t)
        rig.simulator.AdvanceTo(last)
    assert rig.refused() == {
        "too large a step": 0.0,
        "not finite": 2.0,
        "a joint missing": 1.0,
        "malformed": 1.0,
    }
    assert rig.commands() == 1
    np.testing.assert_array_equal(rig.set_point()[:3], [1.0, 2.0, 3.0])


def test_a_controller_run_again_is_a_new_session_once_commands_have_stopped():
    """The second `simulate --plant lcm` against one driver counts its time from 0 again:
    its commands were all older than the first run's last, so the robot never moved."""
    rig = ServoRig()
    rig.command(NAMES, [1.0, 2.0, 3.0], 2.5)  # the first run's last command, taken at t = 0
    rig.simulator.AdvanceTo(0.0005)
    rig.command(NAMES, [1.1, 2.0, 3.0], 0.001)  # the next run's first: older
    rig.simulator.AdvanceTo(0.0015)  # read at 1 ms, as if the first run still sent
    np.testing.assert_array_equal(rig.set_point()[:3], [1.0, 2.0, 3.0])
    rig.simulator.AdvanceTo(0.0035)  # no command taken for over two periods: a new session
    np.testing.assert_array_equal(rig.set_point(), [1.1, 2.0, 3.0, 0.0, 0.0, 0.0])
    assert rig.commands() == 2
    rig.command(NAMES, [1.102, 2.0, 3.0], 0.003)  # and it goes on at its own rate
    rig.simulator.AdvanceTo(0.0045)
    np.testing.assert_allclose(rig.set_point(), [1.102, 2.0, 3.0, 1.0, 0.0, 0.0], atol=1e-9)


def test_the_encoder_publishes_names_positions_and_time():
    encoder = RobotStateEncoder(NAMES)
    context = encoder.CreateDefaultContext()
    context.SetTime(0.25)
    encoder.GetInputPort("state").FixValue(context, np.r_[Q0, 1.0, 1.0, 1.0])
    message = encoder.GetOutputPort("message").Eval(context)
    assert list(message.joint_name) == NAMES and message.num_joints == 3
    np.testing.assert_allclose(message.joint_position, Q0, rtol=1e-7)  # float32 on the wire
    assert message.utime == 250000


def test_an_unknown_driver_plant_is_a_clear_error():
    with pytest.raises(ScenarioError, match="'dynamic' or 'kinematic'"):
        BuildRobotDriver(line_scenario(), plant_mode="lcm")


def test_the_driver_warns_of_a_ringing_servo_as_a_simulation_does(caplog):
    scenario = line_scenario()
    scenario.plant.pd.prismatic_kd = 1.0
    BuildRobotDriver(scenario, plant_mode="kinematic")
    assert "underdamped" not in caplog.text  # a kinematic driver has no servo to ring
    BuildRobotDriver(scenario)
    assert "plant.pd: prismatic_kd 1 with prismatic_kp 200000 leaves the servo underdamped" in (
        caplog.text
    )


# ------------------------------------------------------- a controller driving the driver


def drive(scenario, plant_mode, seconds=0.4):
    """The scenario's controller and the driver in one process on one memq:// bus, stepped in
    turn half a period apart; returns (tip displacement (m), status, the LcmRobot)."""
    sim = BuildSimulation(scenario)
    sim.controller.wall_clock = False  # stepped by hand, not at real time
    driver = BuildRobotDriver(scenario, plant_mode=plant_mode, lcm=sim.hardware.lcm)
    robot = StartRobotDriver(driver, realtime_rate=0.0)
    simulator = Simulator(sim.diagram)
    context = simulator.get_mutable_context()
    robot.AdvanceTo(0.5 * H)  # the driver's first state is out
    sim.hardware.ReceiveFirstState(context, 1.0)
    simulator.Initialize()
    for k in range(round(seconds / H)):
        robot.AdvanceTo((k + 1.5) * H)
        simulator.AdvanceTo((k + 1) * H)
    receiver = sim.hardware.receiver
    q = receiver.GetOutputPort("robot_state").Eval(receiver.GetMyContextFromRoot(context))[:7]
    kinematics = Kinematics(sim.model.plant)
    tip = sim.model.task_frames["tool_tip"]
    moved = kinematics(tip, q).p_WF - kinematics(tip, sim.model.q0).p_WF
    controller = sim.controller.GetMyContextFromRoot(context)
    status = Status(int(sim.controller.GetOutputPort("status").Eval(controller)[0]))
    return moved, status, sim.hardware


@pytest.mark.parametrize("plant_mode", DRIVER_PLANT_MODES)
def test_a_scenario_drives_the_simulated_robot_at_the_speed_asked(plant_mode):
    """Over LCM the state answers a command ticks later; stepping from the command (lcm
    mode's default) the tool still moves at the surgeon's speed, on the line."""
    moved, status, robot = drive(line_scenario(), plant_mode)
    assert status == Status.OK and robot.publisher.withheld == 0
    assert robot.publisher.published >= 399
    assert moved[0] == pytest.approx(LINE_SPEED * 0.4, rel=0.05)
    assert np.hypot(*moved[1:]) <= 1e-6


def test_stepping_from_the_late_measured_state_moves_the_tool_at_a_fraction_of_the_speed():
    """Why lcm mode steps from the command: from the reading, ticks late, the tool moves at
    about 1/L of the speed asked."""
    moved, status, _ = drive(line_scenario(step_from="measured"), "kinematic")
    assert status == Status.OK
    assert 0.0 < moved[0] < 0.5 * LINE_SPEED * 0.4


def _StepFromCommandRig():
    """(a DiagramBuilder, a controller stepping from the command with resync_steps 3 that
    keeps the tip on a line along x, q0), for a robot of the test's own."""
    model = MakeControlModel(line_scenario())
    plant, q0 = model.plant, model.q0
    tip = TaskFrame("tool_tip", "tool_tip")
    p0 = Kinematics(plant)(tip, q0).p_WF
    builder = DiagramBuilder()
    controller = builder.AddSystem(
        VirtualFixtureController(
            plant,
            [MoveAlongLine("line", tip, ([*p0], [1.0, 0.0, 0.0]))],
            control_period=H,
            step_from="command",
            resync_steps=3.0,
        )
    )
    return builder, controller, q0


def test_stepping_from_the_command_runs_ahead_of_a_robot_that_does_not_follow():
    """A robot stuck at q0: the command may run ahead of it by resync_steps rate-limited steps
    (and one more step), never further."""
    builder, controller, q0 = _StepFromCommandRig()
    stuck = builder.AddSystem(ConstantVectorSource(np.r_[q0, np.zeros(7)]))
    user = builder.AddSystem(ConstantVectorSource([0, 0, 0, 0.01, 0, 0]))
    builder.Connect(stuck.get_output_port(), controller.get_robot_state_input_port())
    builder.Connect(user.get_output_port(), controller.get_user_input_port())
    log = LogVectorOutput(controller.GetOutputPort("joint_position_command"), builder, H)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.3)
    q_cmd = log.FindLog(simulator.get_context()).data().T
    step = controller.problem.joint_limits.rate * H
    ahead = np.abs(q_cmd - q0) / step  # rate-limited steps ahead of the robot, per joint
    assert np.all(ahead <= 4.0 + 1e-9)
    assert np.max(ahead) > 2.0  # it does push ahead


def test_stepping_from_the_command_ahead_of_a_lagging_robot_never_reverses():
    """A robot that reaches each command 20 ms late: the command runs ahead of its reading
    by resync_steps, and then moves at the robot's pace. Snapped back to the reading, it had
    been sent reversals of several rate-limited steps in one tick (found by review)."""
    builder, controller, q0 = _StepFromCommandRig()
    n = len(q0)
    late = builder.AddSystem(DiscreteTimeDelay(H, 20, 2 * n))
    user = builder.AddSystem(ConstantVectorSource([0, 0, 0, 0.01, 0, 0]))
    builder.Connect(controller.GetOutputPort("joint_state_command"), late.get_input_port())
    builder.Connect(late.get_output_port(), controller.get_robot_state_input_port())
    builder.Connect(user.get_output_port(), controller.get_user_input_port())
    log = LogVectorOutput(controller.GetOutputPort("joint_position_command"), builder, H)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = late.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    context.SetDiscreteState(np.tile(np.r_[q0, np.zeros(n)], 21))  # the robot at rest at q0
    controller.SetInitialCommand(
        controller.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q0
    )
    simulator.AdvanceTo(0.3)
    q_cmd = log.FindLog(simulator.get_context()).data().T
    step = controller.problem.joint_limits.rate * H
    moves = np.diff(q_cmd, axis=0) / step  # each tick's change of the command, in steps
    assert np.all(np.abs(moves) <= 1.0 + 1e-6)
    travel = q_cmd[-1] - q_cmd[0]
    assert np.max(np.abs(travel) / step) > 10.0  # it does move along the line
    backward = moves * np.sign(travel)  # against the joint's own travel
    assert backward.min() > -0.05


def test_bad_step_settings_are_refused():
    with pytest.raises(ScenarioError, match=r"field 'plant\.step_from'"):
        line_scenario(step_from="predicted")
    with pytest.raises(ScenarioError, match=r"field 'plant\.resync_steps'"):
        line_scenario(resync_steps=0.0)
    with pytest.raises(FixtureError, match="step_from"):
        VirtualFixtureController(
            MakeControlModel(line_scenario()).plant,
            [MoveAlongLine("line", TaskFrame("t", "tool_tip"), ([0, 0, 0], [1, 0, 0]))],
            control_period=H,
            step_from="later",
        )


def test_a_hardware_runs_metrics_score_the_ticks_whose_state_was_read():
    """A real robot's stale state logs NaN: the metrics skip those ticks, they do not fail."""
    path = DIAGRAMS / "virtual_rcm.yaml"
    task, kinematics, log, _ = brief_trial(path)
    scenario = LoadScenario(path)
    clean = ComputeMetrics(scenario, [log], task, kinematics)
    gappy = log.rows(slice(None))
    gappy.q[2:4] = np.nan
    metrics = ComputeMetrics(scenario, [gappy], task, kinematics)
    expected = ComputeMetrics(scenario, [log.rows(np.r_[0:2, 4 : log.ticks])], task, kinematics)
    assert metrics["errors"]["pivot_error"] == expected["errors"]["pivot_error"]
    assert clean["errors"]["pivot_error"]["max"] >= expected["errors"]["pivot_error"]["max"]


# ------------------------------------------------------------------------- two processes


def test_the_controller_drives_the_driver_in_another_process_over_udp(tmp_path):
    """The hardware path for real: `vf-drake robot-driver` in its own process, the scenario
    in lcm mode here, UDP multicast between them (a port of this test's own, no loopback of
    other runs), both at real time."""
    url = f"udpm://239.255.76.67:{7700 + os.getpid() % 250}?ttl=0"
    text = line_on_lcm(duration=1.0, first_state_timeout=5.0, lcm_url=url)
    path = tmp_path / "on_udp.yaml"
    path.write_text(text)
    driver = subprocess.Popen(
        [sys.executable, "-m", "vf_drake.cli", "robot-driver", str(path), "--duration", "30"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        result = RunScenario(LoadScenario(path), progress=False)
    finally:
        driver.terminate()
        _, err = driver.communicate(timeout=30)
    log = result.logs[0]
    codes = set(np.unique(log.status[:, 0]).astype(int))
    # On a loaded machine the loop may fall behind real time: it then holds (late, or the
    # state stale), which is right; the figures of an unloaded run are the bench's.
    why = (log.ticks, sorted(codes), result.metrics.get("first_reports"))
    assert log.ticks >= 1000 and codes <= {Status.OK, Status.NON_FINITE, Status.LATE_TICK}, why
    assert result.simulations[0].hardware.publisher.published >= 100
    taken = re.search(r"(\d+) commands taken", err)
    assert taken and int(taken.group(1)) >= 100, err
    sim = result.simulations[0]
    q = log.q[np.flatnonzero(np.isfinite(log.q).all(axis=1))[-1]]
    kinematics = Kinematics(sim.model.plant)
    tip = sim.model.task_frames["tool_tip"]
    moved = kinematics(tip, q).p_WF - kinematics(tip, sim.model.q0).p_WF
    assert moved[0] > 0 and np.hypot(*moved[1:]) <= 1e-4  # along the line, within its 0.1 mm


# ------------------------------------------------------------------------------- the CLI


def test_the_cli_offers_the_driver_plant_modes():
    driver = _parser()._subparsers._group_actions[0].choices["robot-driver"]
    plant = next(a for a in driver._actions if a.dest == "plant")
    assert tuple(plant.choices) == DRIVER_PLANT_MODES


def test_a_bad_driver_duration_is_one_line(capsys):
    assert main(["robot-driver", "virtual_rcm", "--duration", "-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--duration must be > 0 s" in err


def test_the_driver_names_its_robot_and_channels_and_stops(capsys):
    assert main(["robot-driver", "virtual_rcm", "--plant", "kinematic", "--duration", "0.05"]) == 0
    err = capsys.readouterr().err
    assert "state on VF_ROBOT_STATE, commands from VF_ROBOT_COMMAND" in err
    assert "stopped after 0.05 s, 0 commands taken" in err


def test_a_driver_whose_plant_diverges_stops_with_one_line(tmp_path, capsys):
    model = WriteFarMassArm(tmp_path)
    url = f"udpm://239.255.76.67:{7700 + os.getpid() % 250}?ttl=0"
    argv = ["robot-driver", "trocar", "--set", f"robot.model={model}", "--lcm-url", url]
    assert main([*argv, "--duration", "1"]) == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith("vf-drake: error: robot driver stopped at t = "), error
    assert "The SAP solver failed to converge" in error and "inertias" in error


def test_the_driver_cycles_at_the_servo_rate_whatever_the_control_period():
    """A 40 ms controller: the driver still publishes every ms, and the set-point keeps its
    rate between two commands 40 ms apart."""
    scenario = line_scenario(time_step=1e-3)
    scenario.control_period = 0.04
    driver = BuildRobotDriver(scenario, plant_mode="kinematic", lcm=DrakeLcm("memq://"))
    names = driver.servo.joint_names
    states = []
    driver.lcm.Subscribe(scenario.plant.state_channel, states.append)
    robot = StartRobotDriver(driver, realtime_rate=0.0)
    channel = scenario.plant.command_channel
    q1 = driver.q0 + 1e-3
    for t, q in ((0.0, driver.q0), (0.04, q1)):
        driver.lcm.Publish(channel, MakeRobotStateMessage(names, q, t).encode())
        robot.AdvanceTo(t + 0.005)
    robot.AdvanceTo(0.07)  # 25 ms after the second command: less than two control periods
    driver.lcm.HandleSubscriptions(0)
    assert len(states) >= 60  # one state a ms
    context = driver.servo.GetMyContextFromRoot(robot.get_context())
    set_point = driver.servo.GetOutputPort("set_point").Eval(context)
    np.testing.assert_allclose(set_point[7:], 1e-3 / 0.04, rtol=1e-6)  # float32 commands


def test_a_command_too_far_from_the_set_point_is_refused_and_counted(caplog):
    """A stray command (20 rate-limited steps away, from another publisher, say) had moved the
    simulated robot in one set-point; a real driver refuses a discontinuous command."""
    scenario = line_scenario(time_step=1e-3)
    driver = BuildRobotDriver(scenario, plant_mode="kinematic", lcm=DrakeLcm("memq://"))
    rate = driver.servo.max_step / (5.0 * scenario.control_period)
    names = driver.servo.joint_names
    robot = StartRobotDriver(driver, realtime_rate=0.0)
    channel = scenario.plant.command_channel
    stray = driver.q0.copy()
    stray[2] += 20 * rate[2] * scenario.control_period
    for k in range(5):  # the same stray command, and a newer one
        driver.lcm.Publish(channel, MakeRobotStateMessage(names, stray, 1e-3 * (k // 3)).encode())
        robot.AdvanceTo((k + 1) * 1e-3)
    context = driver.servo.GetMyContextFromRoot(robot.get_context())
    np.testing.assert_array_equal(
        driver.servo.GetOutputPort("set_point").Eval(context), np.r_[driver.q0, np.zeros(7)]
    )
    assert driver.servo.GetOutputPort("refused").Eval(context)[0] == 2  # once per message
    assert driver.servo.GetOutputPort("commands").Eval(context)[0] == 0
    warned = [r.getMessage() for r in caplog.records if "refused a command" in r.getMessage()]
    assert len(warned) == 1 and f"at joint '{names[2]}' (rad or m), 4 × max_step" in warned[0]
    # A command within reach is taken at once: the robot was not latched.
    near = driver.q0 + 0.9 * driver.servo.max_step
    driver.lcm.Publish(channel, MakeRobotStateMessage(names, near, 0.01).encode())
    robot.AdvanceTo(0.0075)
    np.testing.assert_allclose(
        driver.servo.GetOutputPort("set_point").Eval(context)[:7], near, atol=1e-6
    )


def test_the_driver_summary_counts_every_refused_command_by_its_reason(caplog):
    scenario = line_scenario(time_step=1e-3)
    driver = BuildRobotDriver(scenario, plant_mode="kinematic", lcm=DrakeLcm("memq://"))
    names = driver.servo.joint_names
    robot = StartRobotDriver(driver, realtime_rate=0.0)
    channel = scenario.plant.command_channel
    far = driver.q0 + 2.0 * driver.servo.max_step
    nan = np.r_[np.nan, driver.q0[1:]]
    sent = [
        MakeRobotStateMessage(names, driver.q0, 0.0).encode(),  # taken
        MakeRobotStateMessage(names, far, 0.001).encode(),
        MakeRobotStateMessage(names, nan, 0.002).encode(),
        MakeRobotStateMessage(names[1:], driver.q0[1:], 0.003).encode(),
        b"\x00junk",
        MakeRobotStateMessage(names, nan, 0.005).encode(),
    ]
    for k, data in enumerate(sent):
        driver.lcm.Publish(channel, data)
        robot.AdvanceTo((k + 1.5) * 1e-3)  # each read on one servo cycle, at k + 1 ms
    summary = DriverSummary(driver, robot.get_context(), wall_s=0.5)
    assert summary == {
        "simulated_s": pytest.approx(0.0065),
        "wall_s": 0.5,
        "commands": 1,
        "refused": 5,
        "refusals": {
            "too large a step": 1,
            "not finite": 2,
            "a joint missing": 1,
            "not an lcmt_robot_state": 1,
        },
    }
    assert SummaryLine(summary) == (
        "robot driver: stopped after 0.01 s, 1 commands taken, 5 refused (1 too large a step, "
        "2 not finite, 1 a joint missing, 1 not an lcmt_robot_state)"
    )
    warned = [r.getMessage() for r in caplog.records if "refused a command" in r.getMessage()]
    assert [w.split(":")[1] for w in warned] == [
        " refused a command (too large a step)",
        " refused a command (not finite)",
        " refused a command (a joint missing)",
    ]  # the first of each reason


def test_the_driver_returns_and_prints_its_summary():
    lines = []
    summary = RunRobotDriver(
        line_scenario(), plant_mode="kinematic", duration=0.02, say=lines.append
    )
    assert summary["commands"] == 0 and summary["refused"] == 0 and summary["refusals"] == {}
    assert (
        lines[-1] == SummaryLine(summary) == "robot driver: stopped after 0.02 s, 0 commands taken"
    )


def test_a_command_that_does_not_decode_is_dropped_and_the_last_one_kept():
    scenario = line_scenario(time_step=1e-3)
    driver = BuildRobotDriver(scenario, plant_mode="kinematic", lcm=DrakeLcm("memq://"))
    names = driver.servo.joint_names
    robot = StartRobotDriver(driver, realtime_rate=0.0)
    channel = scenario.plant.command_channel
    q1 = driver.q0 + 0.5 * driver.servo.max_step  # within reach of one command
    driver.lcm.Publish(channel, MakeRobotStateMessage(names, q1, 0.0).encode())
    robot.AdvanceTo(0.01)
    for k in range(20):  # Drake's own serializer raised out of AdvanceTo on the first
        driver.lcm.Publish(channel, b"\x00junk" if k % 2 else b"")
        robot.AdvanceTo(0.01 + (k + 1) * 1e-3)
    context = driver.servo.GetMyContextFromRoot(robot.get_context())
    set_point = driver.servo.GetOutputPort("set_point").Eval(context)
    np.testing.assert_allclose(set_point[:7], q1, atol=1e-6)  # still at the last command
    np.testing.assert_array_equal(set_point[7:], 0.0)
