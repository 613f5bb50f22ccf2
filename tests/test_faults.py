"""Fault injection in closed-loop simulation (issue 9): the robot holds or recovers as documented.

Each test runs a short scenario through :func:`vf_drake.simulation.RunScenario` with one fault
injected — a dropout of the input, spikes on the input and on the encoders, a failing solver, a
late tick, a jump of a fixture's target, a singular pose — and checks both the robot's motion
and that the status log (``TrialLog.status`` and the metrics' ``status_counts``) records every
faulty tick, no more and no fewer.

The faults go in where a real one would: a small LeafSystem between the input source and the
controller (or between the robot and the controller, for the encoders), a solver stub on the
controller's program, and a clock that jumps (a loop overrun).
"""

import numpy as np
import pytest
from pydrake.solvers import SolutionResult
from pydrake.systems.analysis import InitializeParams, Simulator
from pydrake.systems.framework import BasicVector, LeafSystem

import vf_drake.diagram as diagram_module
import vf_drake.simulation as simulation_module
from vf_drake.safety import Status
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario

H = 1e-3  # the scenarios' control period (s)

#: The Steady Hand pushes its tip along a line at 5 mm/s (kinematic robot, scripted surgeon).
LINE = """
description: fault injection, push along a line
task_frames: [{name: tip, frame: tool_tip}]
task: !FixtureListTask
  fixtures: [{type: MoveAlongLine, name: line, frame: tip, direction: [1, 0, 0]}]
  velocity: [0.005, 0.0, 0.0]
duration: 0.4
"""


def _scenario(tmp_path, text=LINE, **overrides):
    path = tmp_path / "fault.yaml"
    path.write_text(text)
    return LoadScenario(path, **overrides)


def _tick_index(t) -> np.ndarray:
    return np.rint(np.asarray(t) / H).astype(int)


class Harness:
    """Installs faults into the next :func:`RunScenario` and keeps the built simulation.

    Args:
        monkeypatch: pytest's monkeypatch (every change is undone after the test).
    """

    def __init__(self, monkeypatch):
        self.simulation = None
        self._input_fault = None
        self._state_fault = None
        self._after_build = []
        self._actions = []
        build = simulation_module.BuildSimulation
        add_input = diagram_module.AddInputSource
        add_noise = diagram_module.AddEncoderNoise

        def build_simulation(*args, **kwargs):
            self.simulation = build(*args, **kwargs)
            for install in self._after_build:
                install(self.simulation)
            return self.simulation

        def add_input_source(builder, *args, **kwargs):
            inputs = add_input(builder, *args, **kwargs)
            if self._input_fault is None:
                return inputs
            fault = builder.AddNamedSystem("input_fault", self._input_fault())
            builder.Connect(inputs.user_input, fault.GetInputPort("user_input"))
            builder.Connect(inputs.user_input_valid, fault.GetInputPort("user_input_valid"))
            return inputs._replace(
                user_input=fault.GetOutputPort("user_input"),
                user_input_valid=fault.GetOutputPort("user_input_valid"),
            )

        def add_encoder_noise(builder, robot_state, n, sigma, period):
            if self._state_fault is None:
                return add_noise(builder, robot_state, n, sigma, period)
            fault = builder.AddNamedSystem("encoder_fault", self._state_fault(n))
            builder.Connect(robot_state, fault.get_input_port())
            return fault.get_output_port(), fault

        harness = self

        class ScheduledSimulator:
            """Drake's Simulator, doing the harness's actions at their times on the way."""

            def __init__(self, diagram, context):
                self._simulator = Simulator(diagram, context)
                self._context = context
                self._pending = sorted(harness._actions, key=lambda a: a[0])

            def AdvanceTo(self, t):
                while self._pending and self._pending[0][0] <= t:
                    when, action = self._pending.pop(0)
                    self._simulator.AdvanceTo(when)
                    action(self._simulator, self._context)
                return self._simulator.AdvanceTo(max(t, self._context.get_time()))

            def __getattr__(self, name):
                return getattr(self._simulator, name)

        monkeypatch.setattr(simulation_module, "BuildSimulation", build_simulation)
        monkeypatch.setattr(diagram_module, "AddInputSource", add_input_source)
        monkeypatch.setattr(diagram_module, "AddEncoderNoise", add_encoder_noise)
        monkeypatch.setattr(simulation_module, "Simulator", ScheduledSimulator)

    def input_fault(self, make_system) -> None:
        """Puts ``make_system()`` between the input source and the controller."""
        self._input_fault = make_system

    def state_fault(self, make_system, scenario) -> None:
        """Puts ``make_system(n)`` between the robot's state and the controller."""
        scenario.noise.encoder = 1e-300  # routes the state through the (patched) noise stage
        self._state_fault = make_system

    def after_build(self, install) -> None:
        """Calls ``install(simulation)`` once the diagram is built."""
        self._after_build.append(install)

    def at(self, time: float, action) -> None:
        """Calls ``action(simulator, context)`` when the simulation reaches ``time``."""
        self._actions.append((time, action))

    def run(self, scenario):
        result = RunScenario(scenario, progress=False)
        return result.logs[0], result.metrics


# ------------------------------------------------------------------------- fault systems


class InputFault(LeafSystem):
    """Passes the user input and its validity through, faulty in chosen time windows.

    .. pydrake_system::

        name: InputFault
        input_ports:
        - user_input
        - user_input_valid
        output_ports:
        - user_input
        - user_input_valid

    Args:
        dropout: (start, stop) windows (s) in which the cable is out: the input reads NaN and
            its validity 0.
        spikes: (start, stop, value) windows in which the input reads ``value`` ([ω; v], rad/s
            and m/s, shape (6,)), validity unchanged.
    """

    def __init__(self, *, dropout=(), spikes=()):
        super().__init__()
        self._dropout = list(dropout)
        self._spikes = [(a, b, np.asarray(v, dtype=float)) for a, b, v in spikes]
        self._user = self.DeclareVectorInputPort("user_input", 6)
        self._valid = self.DeclareVectorInputPort("user_input_valid", 1)
        self.DeclareVectorOutputPort("user_input", 6, self._CalcUser)
        self.DeclareVectorOutputPort("user_input_valid", 1, self._CalcValid)

    def _out(self, context) -> bool:
        t = context.get_time()
        return any(a <= t < b for a, b in self._dropout)

    def _CalcUser(self, context, output: BasicVector):
        t = context.get_time()
        value = self._user.Eval(context)
        if self._out(context):
            value = np.full(6, np.nan)
        for a, b, spike in self._spikes:
            if a <= t < b:
                value = spike
        output.SetFromVector(value)

    def _CalcValid(self, context, output: BasicVector):
        output.SetFromVector([0.0] if self._out(context) else self._valid.Eval(context))


class EncoderFault(LeafSystem):
    """Passes the robot state [q; v] through, with joint ``joint`` reading ``value`` in windows.

    .. pydrake_system::

        name: EncoderFault
        input_ports:
        - state
        output_ports:
        - state
    """

    def __init__(self, n: int, joint: int, windows):
        super().__init__()
        self._n, self._joint = n, joint
        self._windows = [(a, b, float(v)) for a, b, v in windows]
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareVectorOutputPort("state", 2 * n, self._Calc)

    def _Calc(self, context, output: BasicVector):
        x = self._state.Eval(context).copy()
        t = context.get_time()
        for a, b, value in self._windows:
            if a <= t < b:
                x[self._joint] = value
        output.SetFromVector(x)


class FlakySolver:
    """A solver stub around the real one that fails on chosen calls (0-based).

    ``"raise"`` throws (a crashing solver); ``"limit"`` solves and then reports the iteration
    limit (a solver that gave up).
    """

    def __init__(self, solver, failures: dict):
        self._solver = solver
        self.failures = dict(failures)
        self.calls = 0

    def Solve(self, prog, initial_guess, options, result):
        call, self.calls = self.calls, self.calls + 1
        mode = self.failures.get(call)
        if mode == "raise":
            raise RuntimeError("stub: the solver crashed")
        self._solver.Solve(prog, initial_guess, options, result)
        if mode == "limit":
            result.set_solution_result(SolutionResult.kIterationLimit)


# ---------------------------------------------------------------------------------- checks


def _tick_codes(log) -> dict:
    """Each tick's status code, by tick index: the log's row k holds the tick at (k − 1)·h."""
    k = _tick_index(log.t)
    return dict(zip(k[1:] - 1, log.status[1:, 0].astype(int)))


def _ticks_with(log, status) -> list:
    return sorted(k for k, code in _tick_codes(log).items() if code == status)


def _step(log, tick) -> np.ndarray:
    """The joint step that the tick at ``tick``·h commanded: q at the next tick minus q at it."""
    k = list(_tick_index(log.t))
    return log.q[k.index(tick + 1)] - log.q[k.index(tick)]


def _assert_steps_within_rate_limits(log, simulation):
    rate = simulation.controller.problem.joint_limits.rate
    steps = np.abs(np.diff(log.q_cmd, axis=0))
    assert np.all(steps <= rate * H * (1 + 1e-9)), (steps / (rate * H)).max()


def _assert_moving_along_the_line(log, simulation, after_tick, speed=0.005):
    """After ``after_tick`` the tip still travels along x at about the surgeon's speed."""
    tip = simulation.model.task_frames["tip"]
    problem = simulation.controller.problem
    k = _tick_index(log.t)
    start, end = np.flatnonzero(k == after_tick + 5)[0], len(k) - 1
    travelled = (
        problem.FrameKinematics(log.q[end], tip.name).p_WF[0]
        - problem.FrameKinematics(log.q[start], tip.name).p_WF[0]
    )
    assert travelled == pytest.approx(speed * (k[end] - k[start]) * H, rel=0.2)


# ---------------------------------------------------------------------------------- faults


def test_input_dropout_holds_and_resumes_when_the_input_returns(tmp_path, monkeypatch):
    harness = Harness(monkeypatch)
    harness.input_fault(lambda: InputFault(dropout=[(0.1005, 0.2005)]))  # ticks 101 to 200
    log, metrics = harness.run(_scenario(tmp_path))
    out = list(range(101, 201))
    assert _ticks_with(log, Status.INPUT_INVALID) == out
    assert set(_tick_codes(log).values()) == {Status.OK, Status.INPUT_INVALID}
    assert metrics["status_counts"] == {"input_invalid": 100}
    # Held still at the first tick of the dropout, and moving again once it is over.
    k = list(_tick_index(log.t))
    held = log.q[k.index(101) : k.index(201) + 1]
    np.testing.assert_array_equal(held, np.broadcast_to(held[0], held.shape))
    assert np.any(_step(log, 100) != 0) and np.any(_step(log, 201) != 0)
    _assert_moving_along_the_line(log, harness.simulation, after_tick=201)
    _assert_steps_within_rate_limits(log, harness.simulation)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_input_spikes_hold_for_their_ticks_only(tmp_path, monkeypatch):
    spikes = [
        (0.1005, 0.1015, [0, 0, 0, 5.0, 0, 0]),  # tick 101: 5 m/s, fifty times the limit
        (0.1505, 0.1535, [0, 0, 30.0, 0, 0, 0]),  # ticks 151-153: 30 rad/s
        (0.2005, 0.2015, [0, 0, 0, np.nan, 0, 0]),  # tick 201: NaN
        (0.2505, 0.2525, [np.inf, 0, 0, 0, -np.inf, 0]),  # ticks 251-252: ±inf
        (0.3005, 0.3015, [0, 0, 0, 1e300, 1e300, 0]),  # tick 301: absurd but finite
    ]
    harness = Harness(monkeypatch)
    harness.input_fault(lambda: InputFault(spikes=spikes))
    log, metrics = harness.run(_scenario(tmp_path))
    assert _ticks_with(log, Status.INPUT_OUT_OF_RANGE) == [101, 151, 152, 153, 301]
    assert _ticks_with(log, Status.NON_FINITE) == [201, 251, 252]
    assert metrics["status_counts"] == {"input_out_of_range": 5, "non_finite": 3}
    # Why it held, at each reason's first tick (the log rows _ticks_with counts).
    first = metrics["first_reports"]
    assert list(first) == ["input_out_of_range", "non_finite"]
    assert first["input_out_of_range"]["t"] == pytest.approx(log.t[101])
    assert first["input_out_of_range"]["message"].startswith("the user input asks for 5 m/s")
    assert first["non_finite"]["t"] == pytest.approx(log.t[201])
    assert first["non_finite"]["message"] == "the user input is not finite"
    for tick in (101, 151, 152, 153, 201, 251, 252, 301):
        np.testing.assert_array_equal(_step(log, tick), 0.0)
        assert np.any(_step(log, tick + 1) != 0) or tick + 1 in (152, 153, 252)
    _assert_moving_along_the_line(log, harness.simulation, after_tick=301)
    _assert_steps_within_rate_limits(log, harness.simulation)


def test_encoder_spikes_hold_where_the_robot_was_sent(tmp_path, monkeypatch):
    scenario = _scenario(tmp_path)
    harness = Harness(monkeypatch)
    windows = [
        (0.1005, 0.1015, np.nan),  # tick 101: stage_x reads NaN
        (0.2005, 0.2015, 0.02),  # tick 201: stage_x reads 20 mm, a jump of ~19 mm
        (0.3005, 0.3015, -1e300),  # tick 301: an absurd reading
        (0.3505, 0.3535, 0.02),  # ticks 351–353: the same spike, read three times
    ]
    harness.state_fault(lambda n: EncoderFault(n, 0, windows), scenario)
    log, metrics = harness.run(scenario)
    assert _ticks_with(log, Status.NON_FINITE) == [101]
    # A reading no joint could produce holds, and so does the same value read again: it is
    # trusted only once it agrees with where the robot was sent (the next good reading).
    assert _ticks_with(log, Status.STATE_JUMP) == [201, 301, 351, 352, 353]
    assert metrics["status_counts"] == {"non_finite": 1, "state_jump": 5}
    # The robot (the command, on a kinematic robot) never follows the spike.
    _assert_steps_within_rate_limits(log, harness.simulation)
    k = list(_tick_index(log.t))
    for spike in (201, 351, 352, 353):
        np.testing.assert_array_equal(log.q_cmd[k.index(spike + 1)], log.q_cmd[k.index(spike)])
    assert abs(log.q_cmd[k.index(355), 0] - log.q_cmd[k.index(351), 0]) < 1e-4
    _assert_moving_along_the_line(log, harness.simulation, after_tick=354)


def test_a_reading_that_stays_off_where_the_robot_was_sent_holds_until_the_end(
    tmp_path, monkeypatch
):
    # stage_x reads 20 mm off from tick 201 on (an encoder that slipped, a corrupted offset):
    # however long it persists, it never becomes the start of a step.
    scenario = _scenario(tmp_path)
    harness = Harness(monkeypatch)
    harness.state_fault(lambda n: EncoderFault(n, 0, [(0.2005, 10.0, 0.02)]), scenario)
    reports = []

    def read_report(simulator, context):
        controller = harness.simulation.controller
        port = controller.GetOutputPort("status_report")
        reports.append(port.Eval(controller.GetMyContextFromRoot(context)))

    harness.at(0.3, read_report)
    log, metrics = harness.run(scenario)
    k = _tick_index(log.t)
    assert _ticks_with(log, Status.STATE_JUMP) == list(range(201, int(k[-1])))
    assert metrics["first_reports"]["state_jump"]["message"].startswith(
        "the reading of ['stage_x'] jumped"
    )
    assert "has not come back to where the robot was sent" in reports[0].message
    _assert_held_from(log, 201)


def _assert_held_from(log, tick):
    """The command logged from ``tick`` on is the one the hold latched there."""
    k = _tick_index(log.t)
    held = log.q_cmd[k >= tick]
    np.testing.assert_array_equal(held, np.broadcast_to(log.q_cmd[k == tick][0], held.shape))


def test_a_reading_after_an_outage_must_agree_with_where_the_robot_was_sent(tmp_path, monkeypatch):
    # stage_x reads NaN for 0.2 s, then 20 mm off: within what the joint could travel in
    # 0.2 s, but not where the hold kept the robot.
    scenario = _scenario(tmp_path)
    harness = Harness(monkeypatch)
    windows = [(0.1005, 0.3005, np.nan), (0.3005, 10.0, 0.02)]
    harness.state_fault(lambda n: EncoderFault(n, 0, windows), scenario)
    log, metrics = harness.run(scenario)
    k = _tick_index(log.t)
    assert set(metrics["status_counts"]) == {"non_finite", "state_jump"}
    assert _ticks_with(log, Status.STATE_JUMP) == list(range(301, int(k[-1])))
    _assert_held_from(log, 101)


def test_a_failing_solver_holds_on_its_ticks_and_the_robot_recovers(tmp_path, monkeypatch):
    failures = {120: "raise", 121: "raise", 200: "limit", 250: "raise"}
    stubs = []

    def install(simulation):
        for program in simulation.controller.problem.programs:
            # Every tick goes to the solver (no unconstrained first try), which fails on some.
            program.unconstrained_first = False
            program._solver = FlakySolver(program._solver, failures)
            stubs.append(program._solver)

    harness = Harness(monkeypatch)
    harness.after_build(install)
    log, metrics = harness.run(_scenario(tmp_path))
    assert _ticks_with(log, Status.SOLVER_FAILED) == sorted(failures)
    assert metrics["status_counts"] == {"solver_failed": 4}
    # Every tick (0 to 399; the run ends at the tick at 400) asked the solver, and says so.
    assert stubs[0].calls == len(log.t) - 1
    assert metrics["solver_call_share"] == 1.0 and metrics["bound_active_share"] == 1.0
    for tick in failures:
        np.testing.assert_array_equal(_step(log, tick), 0.0)
    assert np.any(_step(log, 122) != 0) and np.any(_step(log, 251) != 0)
    _assert_moving_along_the_line(log, harness.simulation, after_tick=251)
    _assert_steps_within_rate_limits(log, harness.simulation)


def test_a_late_tick_holds_once_and_the_next_tick_moves(tmp_path, monkeypatch):
    def overrun(simulator, context):
        # The loop stalls for 5 periods: the clock jumps, no tick runs in between.
        context.SetTime(context.get_time() + 5 * H)
        simulator.Initialize(InitializeParams(suppress_initialization_events=True))

    harness = Harness(monkeypatch)
    harness.at(0.1505, overrun)  # after the tick at 150: the next one comes at 156
    log, metrics = harness.run(_scenario(tmp_path))
    assert _ticks_with(log, Status.LATE_TICK) == [156]
    assert metrics["status_counts"] == {"late_tick": 1}
    np.testing.assert_array_equal(_step(log, 156), 0.0)
    assert np.any(_step(log, 157) != 0)
    _assert_moving_along_the_line(log, harness.simulation, after_tick=157)
    _assert_steps_within_rate_limits(log, harness.simulation)


#: The Steady Hand holds its tip on a point while the surgeon pushes it (a 1 kHz kinematic loop).
POINT = """
description: fault injection, hold a point while pushed
task_frames: [{name: tip, frame: tool_tip}]
task: !FixtureListTask
  fixtures: [{type: StayOnPoint, name: point, frame: tip}]
  velocity: [0.004, -0.003, 0.0]
duration: 0.6
"""


@pytest.mark.parametrize("recovery", ["approach", "strict"])
def test_a_jump_of_the_target_is_followed_within_the_rate_limits(tmp_path, monkeypatch, recovery):
    jump = np.array([0.0025, 0.0, -0.0015])  # 2.9 mm in one go

    def move_target(simulator, context):
        point = harness.simulation.controller.problem.fixtures[0]
        point.set_target(point.point_W + jump)

    harness = Harness(monkeypatch)
    harness.at(0.1005, move_target)  # between the ticks at 100 and 101
    # The task moves its target on purpose: the fixture follows it from 2.9 mm (its capture
    # distance, 2 mm by default, set wider).
    text = POINT.replace(
        "frame: tip}", f"frame: tip, recovery: {recovery}, capture_distance: 0.005}}"
    )
    log, metrics = harness.run(_scenario(tmp_path, text))
    point = harness.simulation.controller.problem.fixtures[0]
    k = _tick_index(log.t)
    error = log.fixture_errors[:, 0]  # row k: the error the tick at (k − 1)·h saw
    before, after = error[(k >= 2) & (k <= 101)], error[k >= 102]
    assert before.max() <= point.tolerance + 1e-9
    assert after[0] == pytest.approx(np.linalg.norm(jump), abs=1e-6)
    _assert_steps_within_rate_limits(log, harness.simulation)
    if recovery == "strict":
        # Paper-literal: one step cannot get back within ε, so every tick holds, and says so.
        assert set(_ticks_with(log, Status.INFEASIBLE)) == set(range(101, int(k[-1])))
        assert metrics["status_counts"] == {"infeasible": len(after)}
        np.testing.assert_array_equal(
            log.q[k >= 102], np.broadcast_to(log.q[k == 102], (len(after), 7))
        )
        return
    # Approach: back at ≤ 10 mm/s (the correction speed), the error never growing, and once
    # within ε it stays there: no overshoot.
    assert metrics["status_counts"] == {}
    assert np.all(np.diff(after) <= 1e-9), np.diff(after).max()
    assert np.all(-np.diff(after) <= 0.01 * H * (1 + 1e-6))
    inside = np.flatnonzero(after <= point.tolerance)
    assert inside.size and np.all(after[inside[0] :] <= point.tolerance + 1e-9)
    assert inside[0] * H == pytest.approx(
        (np.linalg.norm(jump) - point.tolerance) / 0.01, rel=0.05
    )


#: The 7-DoF serial arm straight up (q = 0): its tip cannot move along the arm's axis.
SINGULAR = """
description: fault injection, the serial arm at its straight-up singularity
robot: {model: package://vf_drake/serial_arm/serial_arm.sdf}
task_frames: [{name: tip, frame: tool_tip}]
task: !FixtureListTask
  fixtures: [{type: StayOnPoint, name: point, frame: tip}]
  velocity: [0.002, 0.0, 0.0]
duration: 0.2
"""


def test_a_singular_pose_holds_with_near_singular_and_names_the_fixture(tmp_path, monkeypatch):
    harness = Harness(monkeypatch)
    log, metrics = harness.run(_scenario(tmp_path, SINGULAR))
    ticks = len(log.t) - 1
    assert _ticks_with(log, Status.NEAR_SINGULAR) == list(range(ticks))
    assert metrics["status_counts"] == {"near_singular": ticks}
    np.testing.assert_array_equal(log.q, 0.0)  # never moved
    # The reason names the fixture whose bounded directions lost rank.
    problem = harness.simulation.controller.problem
    report = problem.Solve(np.zeros(7), np.r_[0, 0, 0, 0.002, 0, 0], H).report
    assert report.status == Status.NEAR_SINGULAR and report.fixtures == ("point",)
    assert "['point'] have lost rank" in report.message
