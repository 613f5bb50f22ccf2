"""VirtualFixtureController: the virtual-fixture control law as a Drake LeafSystem."""

import dataclasses
import math
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from vf_drake.capture_watch import CaptureWatch
from vf_drake.checks import MAX_PERIOD, MIN_PERIOD, finite_positive, sum_is_finite
from vf_drake.errors import FixtureError
from vf_drake.problem import VirtualFixtureProblem
from vf_drake.safety import FirstReports, Status, TickReport

#: Entries of the ``status`` output port, in order.
STATUS_FIELDS = (
    "code",
    "residual",
    "tick_time_us",
    "solve_time_us",
    "solver_called",
    "bound_active",
)
#: Where each tick's step may start (the ``step_from`` argument).
STEP_FROM = ("measured", "command")

# The clock state: the hold latch, the time of the last tick (−1: none), and with the wall
# clock, the wall time minus the diagram time at the first tick (NaN: none yet).
_LATCH, _LAST_TICK, _SCHEDULE = 0, 1, 2

# The reading state's distrust flag: trusted, since a jump (or a non-finite reading), or since
# the reading strayed from where the robot was sent (stepping from the command).
_TRUSTED, _JUMPED, _STRAYED = 0.0, 1.0, 2.0

#: Stepping from the command, how far back (s) the positions sent are kept: a reading within
#: ``resync_steps`` and a step of one of them is a robot that lags along its path; farther
#: from all of them, the robot does not follow (an encoder offset, a reading that crept during
#: a hold), and the tick holds (``STATE_JUMP``).
COMMAND_HISTORY = 0.05

#: Stepping from the command, how often (s) the capture watch also reads the robot's own
#: errors (a pass of the kinematics and the rows: 35–50 µs on the trocar task, 120 µs with the
#: sinus task's clearance queries; every tick while a fixture in the phase is not captured):
#: within ``resync_steps`` of the command the step's start is the command, and a robot that
#: lags there off a fixture is not seen from it. The robot is within ``resync_steps`` and a
#: step of a position sent in the last :data:`COMMAND_HISTORY` s, or the tick holds, so a
#: check every few ticks finds it as surely as one every tick.
READING_WATCH_PERIOD = 0.01


class VirtualFixtureController(LeafSystem):
    """Each control period, solves the fixture problem and commands q + Δq, or holds still.

    .. pydrake_system::

        name: VirtualFixtureController
        input_ports:
        - robot_state
        - user_input
        - user_input_valid (optional)
        - relax (optional)
        - phase (optional)
        - robot_state_fault (optional)
        - user_input_fault (optional)
        output_ports:
        - joint_state_command
        - joint_position_command
        - status
        - fixture_errors
        - goal_errors
        - status_report

    Input ports:
        robot_state: Measured [q; v] of the controlled plant (rad, m; rad/s, m/s), size 2n.
        user_input: The user's desired spatial velocity of the command frame, [ω; v] in world
            (rad/s, m/s), size 6 — Drake's order, rotation first. Sources scale force, joystick
            or master motion into this (see :mod:`vf_drake.inputs`).
        user_input_valid: Size 1; ≥ 0.5 means valid. While it is below 0.5 (stale, invalid or
            paused input) the robot holds. Unconnected means always valid.
        relax: Size 1; ≥ 0.5 while the user explicitly asks to relax the constraints (tolerances
            × ``safety.relax_scale``). Unconnected means never.
        phase: Size 1; the index of the active phase (from a
            :class:`~vf_drake.sequencer.Sequencer`). Unconnected means phase 0. A value that
            is not exactly one of the indices (0.5, NaN, one past the last) holds
            (``INPUT_INVALID``).
        robot_state_fault: Abstract str; why ``robot_state`` is not finite, from its source
            (e.g. :class:`~vf_drake.robot_lcm.LcmRobotStateReceiver`'s ``fault``: a joint
            missing, the state stale and for how long). A hold on a non-finite reading
            (``NON_FINITE``) reports it. Unconnected, the report names no cause.
        user_input_fault: Abstract str; why ``user_input_valid`` is below 0.5, from the input
            source (e.g. :class:`~vf_drake.inputs.force_sensor.ForceSensor`'s: the F/T sensor
            taring, its reading stale or saturated and on which axis). A hold on invalid input
            (``INPUT_INVALID``) reports it. Unconnected, the report names no cause.

    Output ports (all from state and time, updated once per period — no direct feedthrough):
        joint_position_command: q_cmd (rad, m), size n: the tick's target q + Δq, or the held
            position.
        joint_state_command: The servo set-point [q_d(t); v_d] (rad, m; rad/s, m/s), size 2n:
            the step interpolated across the period, q_d(t) = q + s Δq with s = (t − t_k)/h,
            and v_d = Δq/h — what a robot servo does with an incremental command. At the end of
            the period it reaches q + Δq; held, it is the latched position with v_d = 0. It is
            in the plant's joint order; a MultibodyPlant's desired-state port takes its
            actuators' order, so pick them out with ``MakeStateSelectorMatrix`` (as
            :func:`~vf_drake.diagram.AddSimulatedRobot` does).
        status: [code, residual, tick_time_us, solve_time_us, solver_called, bound_active],
            size 6;
            ``code`` is a :class:`~vf_drake.safety.Status`; ``tick_time_us`` is the controller's
            own work, from its inputs read to its state written (the upstream systems that the
            input ports evaluate on demand are not counted); ``solver_called`` is 1 when the
            Drake solver ran, 0 when the objective's own minimiser or the active-set step
            answered; ``bound_active`` is 1 unless the step is the objective's own minimiser
            (a bound or the box binds, or the solver ran; :mod:`vf_drake.program`).
        fixture_errors: Each fixture's signed error (m or rad), size F, in
            ``problem.fixtures`` order, from the last tick (before the first, at the
            initialization event's state); NaN for fixtures of inactive phases.
        goal_errors: The active phase's goal errors (m or rad), size G (padded with 0), from
            the last tick or the initialization.
        status_report: The last :class:`~vf_drake.safety.TickReport` (abstract), with the
            reason and the fixtures involved. The first report of each status other than OK
            is kept too, with its time: :meth:`first_reports` says why a run held.

    A hold latches the measured position at its first tick and commands it until a tick may
    move again; a hold on a non-finite or jumping reading (``STATE_JUMP``: a joint read moving
    faster than ``safety.max_joint_jump_factor`` × its rate limit), or on one far beyond the
    joint's range (``STATE_OUT_OF_RANGE``: by more than ``safety.max_limit_overrun`` of it),
    latches the last commanded position instead, so a faulty reading is never commanded. After
    a jump or a non-finite reading, the readings stay distrusted (``STATE_JUMP``) until one
    agrees with that position within ``resync_steps`` rate-limited steps: a bad value read
    twice is not trusted the second time, and a robot truly knocked away resumes once its servo
    has brought it back.

    A tick that would move holds instead (``FIXTURE_LOST``, :mod:`vf_drake.capture_watch`)
    while a fixture's error at the step's start lies beyond its capture distance after it was
    within it in this phase, where the last command had it within: a step keeps it within (to
    first order), so the robot did not follow (a servo that cannot hold it, a push), and
    stepping on from there would follow it off the fixture. The hold is where the robot was
    last sent, so a robot that comes back (a push ends, the servo catches up) moves on.
    Stepping from the command (below), the step's start is the command and not the robot: the
    watch then also checks the reading's own errors, every :data:`READING_WATCH_PERIOD` s and
    every tick while a fixture of the phase is not captured (not yet, or lost), so a servo that
    lags off a fixture holds too, and relaxing releases it as in the other mode.

    Where each step starts (``step_from``): the paper's controller solves at the measured q and
    commands q + Δq, which is exact for a robot that reaches each command within the period (a
    simulated servo). A real robot's state reaches the controller some L ticks after the
    command it answers (transport, the driver's cycle, the servo's lag); stepping from that
    stale q, the tool moves at about 1/L of the speed asked. With ``"command"`` each step starts
    where the last command sent the robot and is solved there, so the fixtures hold along the
    commanded motion and the robot follows it at full speed; where a joint's reading is more
    than ``resync_steps`` rate-limited steps from it (the robot blocked, or far behind), the
    step starts on the way from the reading to it, as far along as every joint allows, so the
    command runs at most that far ahead of the robot, on the robot's way, and is never snapped
    back to it (snapped back, a robot 20 ms behind had been sent reversals of 4.7 steps in one
    tick). A robot that lags is found along the path it was sent: a reading farther than
    ``resync_steps`` and one step from every position sent in the last
    :data:`COMMAND_HISTORY` s (an encoder offset, a reading that crept during a hold, a servo
    that does not follow) holds (``STATE_JUMP``) where the robot was sent until they agree
    within ``resync_steps`` — followed, such a reading had moved the command 37 steps in one
    tick, or led it away at full speed. A non-finite or jumping reading holds either way.
    ``fixture_errors`` are those at the step's start: the commanded motion's, in that mode (a
    run's metrics score the robot's instead: :func:`~vf_drake.simulation.RobotFixtureErrors`).

    A tick more than ``safety.late_tick_factor`` periods after the previous one holds
    (``LATE_TICK``). With a real robot the loop runs against the wall clock (``wall_clock``):
    after a stall, Drake's real-time pacing runs the missed ticks back to back, each one period
    apart in the diagram's time and none in the robot's, so lateness is then judged by the wall
    clock too — a tick more than ``late_tick_factor`` periods behind the schedule its first tick
    set holds, and a stalled loop never sends the robot a burst of steps.

    What the fixtures track from tick to tick (a path's closest point) and the programs'
    backoffs live in the problem's Python objects, not in the Context: the initialization
    event resets them (:meth:`~vf_drake.problem.VirtualFixtureProblem.Reset`), so that one
    Diagram simulated again, or a context re-initialized, runs as it first did. Two contexts
    of one Diagram simulated in alternation would share them: simulate one after the other, or
    build a Diagram for each.

    Args:
        plant: The controlled robot's finalized MultibodyPlant (see
            :class:`~vf_drake.problem.VirtualFixtureProblem`).
        fixtures, phases: The task's fixtures, or its phases.
        control_period: h (s), from 1e-5 to 1.
        setpoint_lead: How far ahead (s) ``joint_state_command`` looks along the step: a
            sampled servo that takes the set-point at t and acts until t + δ should get the
            set-point for t + δ (δ = its sample period, e.g. the dynamic plant's time step; h
            for a robot that samples once per period). 0 gives the set-point for t itself.
        step_from: ``"measured"`` (the default) or ``"command"`` (see above).
        resync_steps: With ``step_from="command"``, how far a step may start from the reading
            per joint, in steps of its rate limit × h; > 0.
        wall_clock: Judge lateness by the wall clock as well (see above): for a real robot,
            with the simulation paced at real time. The attribute of the same name may be set
            False to step such a diagram by hand, slower or faster than real time.
        **problem_kwargs: ``joint_limits``, ``command_frame``, ``solver``,
            ``solver_options``, ``safety``, ``diagram`` — see
            :class:`~vf_drake.problem.VirtualFixtureProblem`.
    """

    def __init__(
        self,
        plant,
        fixtures=None,
        *,
        phases=None,
        control_period: float,
        setpoint_lead: float = 0.0,
        step_from: str = "measured",
        resync_steps: float = 3.0,
        wall_clock: bool = False,
        **problem_kwargs,
    ):
        super().__init__()
        control_period = finite_positive(control_period, "control_period", "s")
        if not MIN_PERIOD <= control_period <= MAX_PERIOD:
            raise FixtureError(
                f"control_period must be from {MIN_PERIOD:g} to {MAX_PERIOD:g} s; got "
                f"{control_period:g}"
            )
        if not (np.isfinite(setpoint_lead) and 0 <= setpoint_lead <= control_period):
            raise FixtureError(
                f"setpoint_lead must be in [0, control_period] s; got {setpoint_lead}"
            )
        if step_from not in STEP_FROM:
            raise FixtureError(f"step_from must be 'measured' or 'command'; got {step_from!r}")
        finite_positive(resync_steps, "resync_steps")
        self.setpoint_lead = float(setpoint_lead)
        self._step_from = step_from
        self.wall_clock = bool(wall_clock)
        self.problem = VirtualFixtureProblem(plant, fixtures, phases=phases, **problem_kwargs)
        self.control_period = float(control_period)
        n = plant.num_positions()
        self._n = n
        num_fixtures = len(self.problem.fixtures)
        num_goals = self.problem.max_goals

        self._state_port = self.DeclareVectorInputPort("robot_state", 2 * n)
        self._user_port = self.DeclareVectorInputPort("user_input", 6)
        self._valid_port = self.DeclareVectorInputPort("user_input_valid", 1)
        self._relax_port = self.DeclareVectorInputPort("relax", 1)
        self._phase_port = self.DeclareVectorInputPort("phase", 1)
        self._state_fault_port = self.DeclareAbstractInputPort(
            "robot_state_fault", AbstractValue.Make("")
        )
        self._input_fault_port = self.DeclareAbstractInputPort(
            "user_input_fault", AbstractValue.Make("")
        )

        # command: [q_start; Δq] — the step of this period starts at q_start.
        self._command_state = self.DeclareDiscreteState(2 * n)
        # status: STATUS_FIELDS; clock: the hold latch and the time of the last tick (−1: none).
        self._status_state = self.DeclareDiscreteState(len(STATUS_FIELDS))
        self._clock_state = self.DeclareDiscreteState(np.array([0.0, -1.0, math.nan]))
        # Measured at initialization; NaN in a context that has not been initialized (a problem
        # has ≥ 1 fixture).
        self._errors_state = self.DeclareDiscreteState(np.full(num_fixtures, math.nan))
        self._goals_state = self.DeclareDiscreteState(np.full(max(num_goals, 1), math.nan))
        # The previous tick's trusted reading of q, its time (−1: none), and 1 while a jump is
        # distrusted (until a reading agrees with where the robot was sent), for the jump check.
        self._reading_state = self.DeclareDiscreteState(np.r_[np.zeros(n), -1.0, 0.0])
        limits = self.problem.joint_limits
        self._joint_names = limits.names
        self._jump_rate = self.problem.safety.max_joint_jump_factor * limits.rate
        self._jump_rate_list = self._jump_rate.tolist()
        step = limits.rate * self.control_period  # (n,), rad or m: one rate-limited step
        self._resync = resync_steps * step
        # Stepping from the command: how near a position sent the reading must lie, and the
        # positions sent in the last COMMAND_HISTORY s (a ring, its next slot last).
        self._near = self._resync + step
        self._history_state = None
        if step_from == "command":
            self._history_len = max(1, math.ceil(COMMAND_HISTORY / self.control_period - 1e-9))
            self._history_state = self.DeclareDiscreteState(self._history_len * n + 1)
        # Which fixtures have been within their capture in the current phase (FIXTURE_LOST).
        self._num_phases = len(self.problem.phases)
        self._capture = CaptureWatch(self.problem.fixtures, n, self._num_phases)
        self._watch_every = max(1, round(READING_WATCH_PERIOD / self.control_period))
        self._captured_state = self.DeclareDiscreteState(self._capture.initial_flags())
        self._warned_of_capture = False
        self._report_state = self.DeclareAbstractState(
            AbstractValue.Make(TickReport(Status.OK, dq=np.zeros(n)))
        )
        self._first_reports_state = self.DeclareAbstractState(AbstractValue.Make(FirstReports()))

        self.DeclareVectorOutputPort(
            "joint_state_command",
            2 * n,
            self._CalcStateCommand,
            {self.xd_ticket(), self.time_ticket()},
        )
        self.DeclareVectorOutputPort(
            "joint_position_command", n, self._CalcPositionCommand, {self.xd_ticket()}
        )
        # Outputs that are state are Drake's own copies: no Python runs for them.
        self.DeclareStateOutputPort("status", self._status_state)
        self.DeclareStateOutputPort("fixture_errors", self._errors_state)
        if num_goals:
            self.DeclareStateOutputPort("goal_errors", self._goals_state)
        else:  # the state holds one placeholder entry; the port has none
            self.DeclareVectorOutputPort(
                "goal_errors", 0, self._CalcNoGoals, {self.nothing_ticket()}
            )
        self.DeclareStateOutputPort("status_report", self._report_state)

        self.DeclareInitializationUnrestrictedUpdateEvent(self._Initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.control_period, 0.0, self._Tick)

    # ------------------------------------------------------------------ events

    def _Initialize(self, context, state):
        q = self._state_port.Eval(context)[: self._n]
        if not np.all(np.isfinite(q)):
            raise FixtureError("the initial robot state is not finite")
        overrun = self.problem.joint_limits.overrun(q, self.problem.safety.max_limit_overrun)
        if overrun is not None:  # the first command (a hold) would send the robot there
            raise FixtureError(f"the initial robot state is out of range: {overrun}")
        state.get_mutable_discrete_state(self._command_state).set_value(
            np.concatenate((q, np.zeros(self._n)))
        )
        state.get_mutable_discrete_state(self._reading_state).set_value(
            np.r_[q, context.get_time(), 0.0]
        )
        state.get_mutable_discrete_state(self._captured_state).set_value(
            self._capture.initial_flags()
        )
        if self._history_state is not None:
            state.get_mutable_discrete_state(self._history_state).set_value(
                np.r_[np.tile(q, self._history_len), 0.0]
            )
        # The errors at the start, measured without a step, so that the first logged sample
        # (published before the first tick) is the robot's and not a placeholder.
        self.problem.Reset()
        errors, goals = self.problem.Errors(q, phase=self._phase(context))
        if not self._warned_of_capture:  # once per controller, not per re-initialization
            self._warned_of_capture = True
            self._capture.WarnBeyondCapture(errors)
        state.get_mutable_discrete_state(self._errors_state).set_value(errors)
        if goals.size:
            state.get_mutable_discrete_state(self._goals_state).set_value(goals)

    def _Tick(self, context, state):
        n = self._n
        q = self._state_port.Eval(context)[:n]
        user = self._user_port.Eval(context)
        valid = _flag(self._valid_port, context, default=True)
        relax = _flag(self._relax_port, context, default=False)
        phase = self._phase(context)
        # The tick's own time starts here: evaluating the ports ran the upstream input systems.
        start = time.perf_counter()
        discrete = state.get_mutable_discrete_state()
        command = discrete.get_mutable_vector(self._command_state).get_mutable_value()
        status = discrete.get_mutable_vector(self._status_state).get_mutable_value()
        clock = discrete.get_mutable_vector(self._clock_state).get_mutable_value()
        now = context.get_time()
        gap = now - clock[_LAST_TICK]
        allowed = self.problem.safety.late_tick_factor * self.control_period
        late = clock[_LAST_TICK] >= 0.0 and gap > allowed
        behind = 0.0
        if self.wall_clock:
            offset = time.monotonic() - now
            if math.isnan(clock[_SCHEDULE]):
                clock[_SCHEDULE] = offset  # the first tick sets the schedule
            behind = offset - clock[_SCHEDULE]
        overdue = behind > allowed  # behind the wall clock's schedule: a stall's catch-up
        clock[_LAST_TICK] = now
        reading = discrete.get_mutable_vector(self._reading_state)
        q_finite = sum_is_finite(q)  # finite entries whose sum overflows are no reading either
        history = None
        if self._history_state is not None:
            history = discrete.get_mutable_vector(self._history_state).get_mutable_value()
        jump = self._Jump(q, q_finite, now, reading, command[:n] + command[n:], history)
        start_q = q
        if self.step_from == "command" and jump is None and q_finite:
            # Where the last command sent the robot, but at most resync_steps rate-limited steps
            # from the reading: ahead of a robot that lags or is blocked by no more than that,
            # and never snapped back to it (a reversal of several steps in one tick): a reading
            # farther held in _Jump. An unreadable q goes to the problem, which holds.
            start_q = _Toward(q, command[:n] + command[n:], self._resync)
        result = self.problem.Solve(
            start_q,
            user,
            self.control_period,
            phase=phase,
            relax=relax,
            input_valid=valid and not late and not overdue and jump is None,
        )
        report = result.report
        if jump is not None:
            report = jump
        elif phase < 0 and report.status is Status.INPUT_INVALID:
            report = self._PhaseReport(report, context)
        elif report.status is Status.NON_FINITE and not q_finite:
            report = _Explained(report, self._state_fault_port, context)
        elif report.status is Status.INPUT_INVALID and not valid:
            report = _Explained(report, self._input_fault_port, context)
        elif (late or overdue) and report.status != Status.NON_FINITE:
            # The step's linearisation and rate limits assume one period since the last tick.
            # (An unreadable state says more than lateness: it keeps its own reason.)
            lateness = (
                f"{gap * 1e3:.3g} ms since the last tick"
                if late
                else f"{behind * 1e3:.3g} ms behind the wall clock"
            )
            report = TickReport(
                Status.LATE_TICK,
                (),
                f"{lateness} (period {self.control_period * 1e3:g} ms; late beyond "
                f"{self.problem.safety.late_tick_factor:g} periods, safety.late_tick_factor)",
                np.zeros(n),
            )
        captured = discrete.get_mutable_vector(self._captured_state).get_mutable_value()
        watched = result.fixture_errors
        if start_q is not q and (
            round(now / self.control_period) % self._watch_every == 0
            or self._capture.NeedsReading(watched, captured, phase)
        ):
            watched = self.problem.Errors(q, phase=phase)[0]  # the robot's, not the command's
        lost = self._capture.Check(
            watched,
            captured,
            phase,
            relax,
            lambda: self.problem.Errors(command[:n] + command[n:], phase=phase)[0],
        )
        if lost is not None and report.moves:
            report = lost
        if report.moves:
            command[:n] = start_q
            command[n:] = report.dq
            clock[_LATCH] = 0.0
        else:
            if clock[_LATCH] == 0.0:
                # Latch the hold where the step would start: the robot (or, stepping from the
                # command, where it was sent); where it was sent if q is unreadable, a spike or
                # out of the joints' range (a command there would send the robot there).
                # A fixture lost is held where it was sent, within it: a servo that can
                # bring the robot back (a push that ends) then clears the hold.
                readable = (
                    jump is None
                    and report.status is not Status.STATE_OUT_OF_RANGE
                    and report.status is not Status.FIXTURE_LOST
                    and q_finite
                )
                command[:n] = start_q if readable else command[:n] + command[n:]
            command[n:] = 0.0
            clock[_LATCH] = 1.0
        if history is not None:  # the position sent, into the ring
            slot = int(history[-1])
            history[slot * n : (slot + 1) * n] = command[:n] + command[n:]
            history[-1] = (slot + 1) % self._history_len
        discrete.get_mutable_vector(self._errors_state).SetFromVector(result.fixture_errors)
        if result.goal_errors.size:  # else the goals state is a placeholder no port reads
            discrete.get_mutable_vector(self._goals_state).SetFromVector(result.goal_errors)
        state.get_mutable_abstract_state(self._report_state).set_value(report)
        if report.status is not Status.OK:
            reports = state.get_abstract_state(self._first_reports_state).get_value()
            reports = reports.With(report.status, now, report)
            state.get_mutable_abstract_state(self._first_reports_state).set_value(reports)
        status[0] = float(report.status)
        status[1] = report.residual
        status[3] = report.solve_time_us
        status[4] = float(report.solver_called)
        status[5] = float(report.bound_active)
        status[2] = (time.perf_counter() - start) * 1e6

    @property
    def step_from(self) -> str:
        """Where each tick's step starts, as built: ``"measured"`` or ``"command"`` (read-only:
        stepping from the command keeps state of its own, declared at construction)."""
        return self._step_from

    def _phase(self, context) -> int:
        """The active phase: 0 if the port is unconnected; −1 (a hold) if its value is not one
        of the phases' indices (NaN, 0.5, one past the last)."""
        if not self._phase_port.HasValue(context):
            return 0
        value = float(self._phase_port.Eval(context)[0])
        # An index exactly: a rounded 1.5 had run phase 2, and 0.4 phase 0, with every tick OK.
        if value.is_integer() and 0 <= value < self._num_phases:
            return int(value)
        return -1

    def _PhaseReport(self, report: TickReport, context) -> TickReport:
        """The hold of a phase input that names no phase (``_phase`` −1), quoting it."""
        value = float(self._phase_port.Eval(context)[0])
        message = (
            f"the phase input is {value:.6g}, not one of the task's phases (0 to "
            f"{self._num_phases - 1}, an integer)"
        )
        return dataclasses.replace(report, message=message)

    def _Jump(self, q, q_finite: bool, now, reading, sent, history) -> TickReport | None:
        """A STATE_JUMP hold if a joint's reading moved faster than it can since the last
        trusted one — and, after such a jump, until a reading agrees with ``sent`` (where the
        last command sent the robot, which the hold keeps it at) within ``resync_steps``
        rate-limited steps: a faulty value that persists is never trusted, and a robot truly
        knocked away resumes once the servo has brought it back.

        A non-finite reading (held as NON_FINITE by the problem) is distrusted the same way,
        and, stepping from the command (``history``: the positions sent in the last
        :data:`COMMAND_HISTORY` s, a ring), a reading farther than ``resync_steps`` and a step
        from ``sent`` and from every one of them: it is not a robot that lags along its path.
        ``q_finite`` says whether q's sum is finite (:func:`~vf_drake.checks.sum_is_finite`).
        ``reading`` holds the last trusted finite reading, its time and the distrust flag; it is
        updated here. With ``safety.max_joint_jump_factor`` 0 only the jump itself is not
        checked.
        """
        n = self._n
        checks_jumps = self.problem.safety.max_joint_jump_factor > 0.0
        if history is None and not checks_jumps:
            return None
        previous = reading.get_mutable_value()
        if not q_finite:
            # NaN and ±inf: the problem holds (NON_FINITE). The next finite reading must agree
            # with where the robot was sent: over a long outage anything is within rate × time.
            previous[n + 1] = _JUMPED
            return None
        before = previous.tolist()
        if before[n + 1]:  # distrusted: trusted again once it agrees with `sent`
            if np.all(np.abs(q - sent) <= self._resync):
                previous[:n], previous[n], previous[n + 1] = q, now, _TRUSTED
                return None
            return self._JumpReport(q, sent, now - before[n], since=before[n + 1])
        # Python floats: seven joints are cheaper to compare one by one than as small arrays.
        reading_q = q.tolist()
        elapsed = max(now - before[n], self.control_period)
        if (
            checks_jumps
            and before[n] >= 0.0
            and not all(
                abs(a - b) <= rate * elapsed
                for a, b, rate in zip(reading_q, before, self._jump_rate_list)
            )
        ):
            previous[n + 1] = _JUMPED  # keep the last trusted reading and its time
            return self._JumpReport(q, np.asarray(before[:n]), elapsed)
        previous[:n] = q
        previous[n] = now
        if history is not None and not np.all(np.abs(q - sent) <= self._near):
            sent_before = history[:-1].reshape(self._history_len, n)
            if not np.any(np.all(np.abs(sent_before - q) <= self._near, axis=1)):
                previous[n + 1] = _STRAYED
                return self._JumpReport(q, sent, 0.0, since=_STRAYED)
        return None

    def _JumpReport(self, q, reference, elapsed: float, *, since=_TRUSTED) -> TickReport:
        """The STATE_JUMP report of a reading ``q`` that disagrees with ``reference``: the
        last trusted reading, ``elapsed`` s before; or, distrusted ``since`` a jump or a stray
        ``elapsed`` s ago (0: now), where the robot was sent."""
        moved = np.abs(q - reference)
        allowed = self._jump_rate * elapsed if since == _TRUSTED else self._resync
        jumped = np.flatnonzero(moved > allowed)
        worst = jumped[np.argmax(moved[jumped] / self.problem.joint_limits.rate[jumped])]
        names = [self._joint_names[i] for i in jumped]
        steps = moved[worst] / (self.problem.joint_limits.rate[worst] * self.control_period)
        if since == _STRAYED and elapsed == 0.0:
            why = (
                f"the reading of {names} is farther from where the robot was sent, and from "
                f"its path over the last {COMMAND_HISTORY * 1e3:g} ms, than resync_steps "
                f"allow ({self._joint_names[worst]} {moved[worst]:.3g} away, {steps:.3g} "
                "rate-limited steps): the robot does not follow the commands (an encoder "
                "offset, a reading that crept during a hold, a servo too soft); holding where "
                "it was sent until they agree"
            )
        elif since != _TRUSTED:
            cause = "jumped" if since == _JUMPED else "strayed from it"
            why = (
                f"the reading of {names} has not come back to where the robot was sent since "
                f"it {cause} {elapsed * 1e3:.3g} ms ago ({self._joint_names[worst]} "
                f"{moved[worst]:.3g} away): holding there until they agree"
            )
        else:
            why = (
                f"the reading of {names} jumped ({self._joint_names[worst]} by "
                f"{moved[worst]:.3g} in {elapsed * 1e3:.3g} ms, over "
                f"{self.problem.safety.max_joint_jump_factor:g}× its rate limit): a sensor "
                "spike; holding where the robot was sent"
            )
        return TickReport(Status.STATE_JUMP, (), why, np.zeros(len(q)))

    def SetInitialCommand(self, context, q0) -> None:
        """Sets the command state to [q0; 0] (rad, m), e.g. before the first tick.

        Needed where the robot state is the command itself (a kinematic robot); the
        initialization event then reads q0 back.
        """
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (self._n,) or not np.all(np.isfinite(q0)):
            raise FixtureError(f"the initial command must be {self._n} finite joint positions")
        context.SetDiscreteState(self._command_state, np.concatenate((q0, np.zeros(self._n))))

    # ----------------------------------------------------------------- outputs

    def _CalcPositionCommand(self, context, output: BasicVector):
        command = context.get_discrete_state(self._command_state).value()
        output.SetFromVector(command[: self._n] + command[self._n :])

    def _CalcStateCommand(self, context, output: BasicVector):
        # The step is spread over the period, as a servo interpolates an incremental command:
        # q_d(t) = q_start + s Δq, s = (t + lead − t_k)/h in [0, 1], v_d = Δq/h until it ends.
        n = self._n
        command = context.get_discrete_state(self._command_state).value()
        last = context.get_discrete_state(self._clock_state).GetAtIndex(_LAST_TICK)
        elapsed = context.get_time() + self.setpoint_lead - last if last >= 0.0 else 0.0
        # Exactly 1 at the period's end (float time would give 0.9999…: the target, not near it).
        s = (
            1.0
            if elapsed >= self.control_period * (1.0 - 1e-9)
            else max(elapsed, 0.0) / self.control_period
        )
        value = output.get_mutable_value()
        value[:n] = command[:n] + s * command[n:]
        if elapsed <= self.control_period * (1.0 + 1e-9):
            value[n:] = command[n:] / self.control_period
        else:
            value[n:] = 0.0

    def _CalcNoGoals(self, context, output: BasicVector):
        pass

    # ------------------------------------------------------------------- ports

    def get_robot_state_input_port(self):
        return self._state_port

    def get_user_input_port(self):
        return self._user_port

    def fixture_names(self) -> list[str]:
        """Names of the entries of the ``fixture_errors`` port, in order."""
        return self.problem.fixture_names()

    def first_reports(self, context) -> list[dict]:
        """The first report of each status other than OK in ``context``'s run so far, in the
        order they came: ``[{"reason", "t" (s), "fixtures", "message"}]`` — why it held."""
        return context.get_abstract_state(self._first_reports_state).get_value().AsDicts()


def _Explained(report: TickReport, fault_port, context) -> TickReport:
    """A hold's report with the cause its input's source gives on ``fault_port`` (a str; none
    if the port is unconnected or empty) after its message."""
    fault = fault_port.Eval(context) if fault_port.HasValue(context) else ""
    if not fault:
        return report
    return dataclasses.replace(report, message=f"{report.message}: {fault}")


def _flag(port, context, *, default: bool) -> bool:
    if not port.HasValue(context):
        return default
    value = float(port.Eval(context)[0])
    return math.isfinite(value) and value >= 0.5


def _Toward(q: np.ndarray, sent: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """``sent`` (rad, m; shape (n,)), or, if some joint lies farther than its ``reach`` from
    the reading ``q``, the point on the way from ``q`` to ``sent`` as far along as every joint
    allows: the robot's own way there. (Clamped joint by joint, a lagging arm's step had
    started at a mix of the two, off a fixture both were on.) NaN in ``q`` gives NaN."""
    lead = sent - q
    worst = float(np.max(np.abs(lead) / reach))
    return sent if worst <= 1.0 else q + lead / worst
