"""VirtualFixtureController as a System: ports, one tick, hold latch, closed loop."""

import math
import re
import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, ZeroOrderHold

from vf_drake import (
    FixtureError,
    MoveAlongLine,
    Status,
    TickReport,
    VirtualFixtureController,
)
from vf_drake.controller import STATUS_FIELDS

from mixed_arm import Q0
from tip_fixtures import PUSH, line_along_x

H = 1e-3


@pytest.fixture
def line(tip, tip_kinematics):
    return line_along_x(tip, tip_kinematics)


def _controller(arm, line):
    return VirtualFixtureController(arm, [line], control_period=H)


def _fixed(controller, q, user, valid=None):
    context = controller.CreateDefaultContext()
    controller.get_input_port(0).FixValue(context, np.r_[q, np.zeros(7)])
    controller.GetInputPort("user_input").FixValue(context, user)
    if valid is not None:
        controller.GetInputPort("user_input_valid").FixValue(context, [valid])
    return context


def test_ports_are_declared_and_documented(arm, line):
    c = _controller(arm, line)
    inputs = [c.get_input_port(i).get_name() for i in range(c.num_input_ports())]
    outputs = [c.get_output_port(i).get_name() for i in range(c.num_output_ports())]
    assert inputs == [
        "robot_state",
        "user_input",
        "user_input_valid",
        "relax",
        "phase",
        "robot_state_fault",
        "user_input_fault",
    ]
    assert outputs == [
        "joint_state_command",
        "joint_position_command",
        "status",
        "fixture_errors",
        "goal_errors",
        "status_report",
    ]
    # Documented in the order they are declared (get_output_port(0) is the first listed).
    doc = VirtualFixtureController.__doc__
    listed = [re.search(rf"- {name}( \(optional\))?\n", doc).start() for name in inputs + outputs]
    assert listed == sorted(listed)
    assert c.GetOutputPort("status").size() == len(STATUS_FIELDS)
    assert c.GetOutputPort("fixture_errors").size() == 1
    assert c.fixture_names() == ["line"]


def test_outputs_have_no_direct_feedthrough(arm, line):
    c = _controller(arm, line)
    for i in range(c.num_input_ports()):
        for j in range(c.num_output_ports()):
            assert not c.HasDirectFeedthrough(i, j)


def test_one_tick_commands_q_plus_dq_within_the_bound(arm, line, tip_kinematics):
    c = _controller(arm, line)
    context = _fixed(c, Q0, PUSH)
    simulator = Simulator(c, context)
    simulator.AdvanceTo(0.5 * H)  # initialization + the tick at t = 0
    q_cmd = c.GetOutputPort("joint_position_command").Eval(context)
    qv_cmd = c.GetOutputPort("joint_state_command").Eval(context)
    dq = q_cmd - Q0
    np.testing.assert_allclose(qv_cmd[7:], dq / H)
    assert np.linalg.norm(dq) > 0
    motion = tip_kinematics.J_WF @ dq
    assert motion[3] == pytest.approx(PUSH[3] * H, rel=0.02)  # along the line
    assert abs(motion[4]) <= 1e-4  # across: within ε
    status = c.GetOutputPort("status").Eval(context)
    assert status[0] == Status.OK and status[2] > 0 and status[3] > 0
    report = c.GetOutputPort("status_report").Eval(context)
    assert isinstance(report, TickReport) and report.status == Status.OK
    assert status[4] == float(report.solver_called)
    assert c.GetOutputPort("fixture_errors").Eval(context)[0] == pytest.approx(0.0, abs=1e-12)


def test_the_errors_before_the_first_tick_are_measured_at_initialization(arm, tip, tip_kinematics):
    # The line 2 mm off the tip: a logger's first sample, published before the first tick,
    # must read 2 mm (not a placeholder's 0 or NaN), and nothing has moved.
    offset = MoveAlongLine("line", tip, ([*(tip_kinematics.p_WF + [0, 2e-3, 0])], [1, 0, 0]))
    c = _controller(arm, offset)
    fresh = c.CreateDefaultContext()
    assert np.isnan(c.GetOutputPort("fixture_errors").Eval(fresh)[0])  # never initialized
    context = _fixed(c, Q0, PUSH)
    simulator = Simulator(c, context)
    simulator.Initialize()
    assert c.GetOutputPort("fixture_errors").Eval(context)[0] == pytest.approx(2e-3)
    assert c.GetOutputPort("status").Eval(context)[2] == 0.0  # no tick has run yet
    np.testing.assert_array_equal(c.GetOutputPort("joint_position_command").Eval(context), Q0)
    # The problem's own, without a step: unmeasurable at a non-finite q.
    assert c.problem.Errors(Q0)[0][0] == pytest.approx(2e-3)
    assert np.isnan(c.problem.Errors(np.full(7, np.nan))[0][0])


def test_invalid_input_latches_a_hold_at_the_measured_position(arm, line):
    c = _controller(arm, line)
    context = _fixed(c, Q0, PUSH, valid=0.0)
    simulator = Simulator(c, context)
    simulator.AdvanceTo(0.5 * H)
    np.testing.assert_array_equal(c.GetOutputPort("joint_position_command").Eval(context), Q0)
    assert c.GetOutputPort("status").Eval(context)[0] == Status.INPUT_INVALID
    report = c.GetOutputPort("status_report").Eval(context)
    assert report.status == Status.INPUT_INVALID and "stale" in report.message
    # The robot is pushed while holding, at half its rate limits: the command stays latched.
    rate = c.problem.joint_limits.rate
    for k in range(1, 6):
        c.get_input_port(0).FixValue(context, np.r_[Q0 + 0.5 * rate * H * k, np.zeros(7)])
        simulator.AdvanceTo((k + 0.5) * H)
    pushed = Q0 + 2.5 * rate * H
    np.testing.assert_array_equal(c.GetOutputPort("joint_position_command").Eval(context), Q0)
    np.testing.assert_array_equal(c.GetOutputPort("joint_state_command").Eval(context)[7:], 0)
    # The input returns: motion resumes from the measured position.
    c.GetInputPort("user_input_valid").FixValue(context, [1.0])
    simulator.AdvanceTo(6.5 * H)
    q_cmd = c.GetOutputPort("joint_position_command").Eval(context)
    assert c.GetOutputPort("status").Eval(context)[0] == Status.OK
    assert 0 < np.max(np.abs(q_cmd - pushed) / (rate * H)) <= 1.0 + 1e-9


def test_the_first_and_last_report_of_each_hold_are_kept_with_their_times(arm, line):
    c = _controller(arm, line)
    context = _fixed(c, Q0, PUSH, valid=1.0)
    simulator = Simulator(c, context)
    simulator.AdvanceTo(2.5 * H)  # ticks at 0, h, 2h: moving
    assert c.first_reports(context) == []
    c.GetInputPort("user_input_valid").FixValue(context, [0.0])
    simulator.AdvanceTo(4.5 * H)  # held at 3h and 4h: the first and the last are kept
    c.GetInputPort("user_input_valid").FixValue(context, [1.0])
    c.GetInputPort("user_input").FixValue(context, [math.nan] * 6)
    simulator.AdvanceTo(5.5 * H)
    assert c.first_reports(context) == [
        {
            "reason": "input_invalid",
            "t": pytest.approx(3 * H),
            "fixtures": [],
            "message": "the user input is invalid or stale",
            "last": {
                "t": pytest.approx(4 * H),
                "fixtures": [],
                "message": "the user input is invalid or stale",
            },
        },
        {
            "reason": "non_finite",
            "t": pytest.approx(5 * H),
            "fixtures": [],
            "message": "the user input is not finite",
            "last": {
                "t": pytest.approx(5 * H),
                "fixtures": [],
                "message": "the user input is not finite",
            },
        },
    ]
    assert c.first_reports(c.CreateDefaultContext()) == []  # each run (context) its own


def _closed_loop(arm, line, user, duration):
    """The controller driving a kinematic robot (a zero-order hold of its own command)."""
    builder = DiagramBuilder()
    # A robot that samples its set-point once per period, after the tick.
    c = builder.AddSystem(VirtualFixtureController(arm, [line], control_period=H, setpoint_lead=H))
    robot = builder.AddSystem(ZeroOrderHold(H, 14))
    source = builder.AddSystem(ConstantVectorSource(user))
    builder.Connect(c.GetOutputPort("joint_state_command"), robot.get_input_port())
    builder.Connect(robot.get_output_port(), c.get_input_port(0))
    builder.Connect(source.get_output_port(), c.GetInputPort("user_input"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    robot.SetVectorState(robot.GetMyMutableContextFromRoot(context), np.r_[Q0, np.zeros(7)])
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(duration)
    q = robot.GetMyContextFromRoot(context).get_discrete_state_vector().value()[:7]
    return c, c.problem.FrameKinematics(q, "tip")


def test_closed_loop_follows_the_line_and_stays_within_tolerance(arm, line, tip_kinematics):
    _, k = _closed_loop(arm, line, PUSH, 0.3)
    travelled = k.p_WF[0] - tip_kinematics.p_WF[0]
    assert travelled == pytest.approx(PUSH[3] * 0.3, rel=0.05)
    assert line.error(k) <= line.tolerance


def test_closed_loop_absorbs_a_disturbance(arm, tip, tip_kinematics):
    off = MoveAlongLine("line", tip, ([*(tip_kinematics.p_WF + [0, 0.002, 0])], [1.0, 0, 0]))
    _, k = _closed_loop(arm, off, np.zeros(6), 0.4)
    assert off.error(k) < 1e-6  # 2 mm off at 10 mm/s correction: back within 0.2 s


@pytest.mark.parametrize("period", [-1e-3, 0.0, math.inf, "1e-3", None, True])
def test_bad_control_period_is_refused(arm, line, period):
    # A string or None too: not a TypeError from deep inside, but the same one line.
    with pytest.raises(FixtureError, match=r"^control_period must be finite and > 0 s; got "):
        VirtualFixtureController(arm, [line], control_period=period)


@pytest.mark.parametrize("period", [1e-9, 100.0])
def test_a_control_period_out_of_range_is_refused(arm, line, period):
    with pytest.raises(FixtureError, match=r"^control_period must be from 1e-05 to 1 s; got "):
        VirtualFixtureController(arm, [line], control_period=period)


@pytest.mark.parametrize(
    "fixtures, message",
    [
        (lambda line: line, r"^fixtures must be a list of Fixtures; got MoveAlongLine$"),
        (lambda line: "tip", r"^fixtures must be a list of Fixtures; got str$"),
        (lambda line: [line, "tip"], r"^fixtures must be Fixtures; got a str$"),
        (lambda line: [], r"^every phase needs at least one fixture$"),
    ],
    ids=["a_lone_fixture", "a_string", "a_string_among_them", "none"],
)
def test_fixtures_that_are_not_a_list_of_fixtures_are_refused(arm, line, fixtures, message):
    with pytest.raises(FixtureError, match=message):
        VirtualFixtureController(arm, fixtures(line), control_period=1e-3)


def test_fixtures_may_be_any_iterable_of_fixtures(arm, line):
    controller = VirtualFixtureController(arm, (f for f in [line]), control_period=1e-3)
    assert controller.problem.fixtures == [line]


def test_control_period_may_be_a_numpy_scalar(arm, line):
    controller = VirtualFixtureController(arm, [line], control_period=np.float32(1e-3))
    assert controller.control_period == pytest.approx(1e-3) and controller.control_period > 0


def test_non_finite_initial_state_is_refused(arm, line):
    c = _controller(arm, line)
    context = _fixed(c, np.full(7, np.nan), np.zeros(6))
    with pytest.raises(FixtureError, match="initial robot state is not finite"):
        Simulator(c, context).Initialize()


def test_an_initial_state_far_out_of_range_is_refused(arm, line):
    # The first command is a hold where the robot reads: 10 m on a 0.4 m stage, here.
    c = _controller(arm, line)
    q = Q0.copy()
    q[1] = 10.0
    context = _fixed(c, q, np.zeros(6))
    with pytest.raises(FixtureError, match=r"initial robot state is out of range: joint 'j2'"):
        Simulator(c, context).Initialize()


def test_a_late_tick_holds_and_the_next_on_time_tick_moves(arm, line):
    c = _controller(arm, line)
    context = _fixed(c, Q0, PUSH)
    simulator = Simulator(c, context)
    simulator.AdvanceTo(2.5 * H)  # ticks at 0, h, 2h
    assert c.GetOutputPort("status").Eval(context)[0] == Status.OK
    # The loop overran: the clock jumps, and the next tick comes at 8h, 6 periods late.
    context.SetTime(7.5 * H)
    simulator.Initialize()  # Drake asks for it after a time jump; the tick state survives
    simulator.AdvanceTo(8.5 * H)
    report = c.GetOutputPort("status_report").Eval(context)
    assert report.status == Status.LATE_TICK, report
    assert report.message == (
        "6 ms since the last tick (period 1 ms; late beyond 1.5 periods, safety.late_tick_factor)"
    )
    np.testing.assert_array_equal(c.GetOutputPort("joint_state_command").Eval(context)[7:], 0)
    simulator.AdvanceTo(9.5 * H)  # back on time
    assert c.GetOutputPort("status").Eval(context)[0] == Status.OK


def _paced_with_a_stall(arm, line, *, wall_clock):
    """The controller at real time against a still robot, its loop stalled for 30 ms at 50 ms;
    returns the logged (t, status codes, q_cmd)."""
    builder = DiagramBuilder()
    c = builder.AddSystem(
        VirtualFixtureController(arm, [line], control_period=H, wall_clock=wall_clock)
    )
    robot = builder.AddSystem(ConstantVectorSource(np.r_[Q0, np.zeros(7)]))
    user = builder.AddSystem(ConstantVectorSource(PUSH))
    builder.Connect(robot.get_output_port(), c.get_input_port(0))
    builder.Connect(user.get_output_port(), c.GetInputPort("user_input"))
    status = LogVectorOutput(c.GetOutputPort("status"), builder, H)
    command = LogVectorOutput(c.GetOutputPort("joint_position_command"), builder, H)
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(1.0)
    simulator.AdvanceTo(0.05)
    time.sleep(0.03)  # the loop stalls; Drake then runs the missed ticks back to back
    simulator.AdvanceTo(0.2)
    context = simulator.get_context()
    log = status.FindLog(context)
    return log.sample_times(), log.data()[0].astype(int), command.FindLog(context).data().T


def test_with_the_wall_clock_a_stalled_loops_catch_up_ticks_hold(arm, line):
    """Against a real robot the missed ticks of a stall would send it a burst of steps, each
    one period apart in the diagram's time only: judged by the wall clock, they hold."""
    t, codes, q_cmd = _paced_with_a_stall(arm, line, wall_clock=True)
    late = codes == Status.LATE_TICK
    assert np.sum(late[(t > 0.05) & (t < 0.085)]) >= 20
    assert np.mean(codes[t > 0.15] == Status.OK) >= 0.5  # caught up, it moves again
    # No step while late: the hold latches where the (still) robot is.
    np.testing.assert_array_equal(q_cmd[late], np.broadcast_to(Q0, q_cmd[late].shape))
    # The diagram's own clock cannot see the stall: every tick is one period after the last.
    _, codes, _ = _paced_with_a_stall(arm, line, wall_clock=False)
    assert not np.any(codes == Status.LATE_TICK)
