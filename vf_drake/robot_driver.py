"""A simulated robot behind LCM: the scenario's robot as its driver would run it.

``vf-drake robot-driver SCENARIO`` runs the scenario's simulated robot — the dynamic plant
(SAP, PD servo and feedforward, as ``plant: {mode: dynamic}``) or the kinematic robot — at real
time, and speaks :mod:`vf_drake.robot_lcm`'s protocol from the robot's side: once per servo
cycle (the plant's time step, whatever the control period) it publishes ``lcmt_robot_state`` on
the state channel and takes the latest position command from the command channel.
``vf-drake simulate SCENARIO --plant lcm`` in another process (or on another machine) then
drives it: a dry run of the hardware path, with the controller and the robot apart as they are
on hardware.

As a position-controlled robot's driver does, it holds where it starts (the scenario's initial
joints) until the first command, keeps the last command when commands stop, and ignores a
command that is malformed, not finite, or not newer than the last one (after commands have
stopped for a moment, one of another time starts a new session: a controller run again). It
refuses a command farther from its set-point than :data:`MAX_COMMAND_STEPS` steps of the
joint's velocity limit over a control period, as a real driver refuses a discontinuous one:
the robot holds its set-point. Every command ignored or refused but an old one is counted by
its reason (:data:`REFUSALS`, and a datagram that is not an ``lcmt_robot_state`` at all), and
the first of each reason is logged.
"""

import copy
import dataclasses
import logging
import math
import sys
import time
from typing import NamedTuple

import numpy as np
from drake import lcmt_robot_state
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem, LcmSubscriberSystem

from vf_drake.errors import ScenarioError, SimulationError
from vf_drake.lcm_bus import DroppingSerializer
from vf_drake.robot_lcm import MakeRobotStateMessage, MessageFault, MessagePositions
from vf_drake.robot_systems import WarnIfServoRings

#: The plant modes a driver simulates.
DRIVER_PLANT_MODES = ("dynamic", "kinematic")

#: A command older than this many control periods is the last one: the set-point stops moving.
STOPPED_PERIODS = 2.0

#: The farthest a command may be from the set-point, in steps of each joint's velocity limit ×
#: the control period (the controller's own margin, ``AddLcmRobot``'s ``max_step_factor``).
MAX_COMMAND_STEPS = 5.0

#: Why LcmCommandServo refuses a command, in the order of its ``refused`` output: farther than
#: ``max_step`` from the set-point; a joint's position NaN or infinite; a joint of the robot's
#: not named; the counts disagreeing or a name twice.
REFUSALS = ("too large a step", "not finite", "a joint missing", "malformed")

#: What the driver's last line calls a datagram on the command channel that does not decode.
UNDECODED = "not an lcmt_robot_state"

# LcmCommandServo's bookkeeping state: [the latest command's utime (µs), the diagram time it
# arrived (s), commands taken, the last refused one's utime (µs), then the commands refused
# for each of REFUSALS].
_LATEST_UTIME, _ARRIVAL, _COUNT, _REFUSED_UTIME, _REFUSED = range(5)

_log = logging.getLogger("vf_drake")


class LcmCommandServo(LeafSystem):
    """The latest position command (``lcmt_robot_state``) as the servo's set-point.

    .. pydrake_system::

        name: LcmCommandServo
        input_ports:
        - message
        output_ports:
        - set_point
        - commands
        - refused

    Input ports:
        message: The latest command (abstract ``lcmt_robot_state``), from an
            ``LcmSubscriberSystem``.

    Output ports:
        set_point: [q_d; v_d] (rad, m; rad/s, m/s), size 2n: q_d the latest good command
            (``q0`` before the first), v_d its rate — the change from the command before over
            their ``utime`` difference — until no new command has come for
            :data:`STOPPED_PERIODS` control periods, then 0.
        commands: How many good commands were taken, size 1.
        refused: How many commands were refused for each of :data:`REFUSALS` (in that order),
            size 4: a command is counted once (by its ``utime``) however often it is read. A
            good command older than the last one taken is ignored, not counted (after a pause
            it starts a new session).

    Args:
        joint_names: The robot's joint names in position order (commands match by name).
        q0: Where the robot starts (rad, m), shape (n,).
        period: How often the latest message is read (s): the servo's cycle.
        control_period: How often commands come (s); ``period`` if None.
        max_step: The farthest a command may be from the set-point per joint (rad, m), shape
            (n,) or scalar, > 0; None takes any.
    """

    def __init__(
        self,
        joint_names,
        q0,
        *,
        period: float,
        control_period: float | None = None,
        max_step=None,
    ):
        super().__init__()
        self.joint_names = list(joint_names)
        n = len(self.joint_names)
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ScenarioError(f"the robot's start must be {n} finite joint positions")
        self._n = n
        self.max_step = None
        if max_step is not None:
            self.max_step = np.broadcast_to(np.asarray(max_step, dtype=float), (n,)).copy()
            if not np.all(np.isfinite(self.max_step) & (self.max_step > 0)):
                raise ScenarioError(f"max_step must be finite and > 0 per joint; got {max_step}")
        self._stopped_after = STOPPED_PERIODS * float(control_period or period)
        self._message = self.DeclareAbstractInputPort(
            "message", AbstractValue.Make(lcmt_robot_state())
        )
        self._set_point = self.DeclareDiscreteState(np.r_[q0, np.zeros(n)])
        book = np.r_[-1.0, -math.inf, 0.0, -1.0, np.zeros(len(REFUSALS))]
        self._book = self.DeclareDiscreteState(book)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)
        self.DeclareStateOutputPort("set_point", self._set_point)
        self.DeclareVectorOutputPort("commands", 1, self._CalcCommands)
        self.DeclareVectorOutputPort("refused", len(REFUSALS), self._CalcRefused)

    def _Update(self, context, discrete_state):
        n = self._n
        message = self._message.Eval(context)
        set_point = discrete_state.get_mutable_value(self._set_point)
        book = discrete_state.get_mutable_value(self._book)
        q = MessagePositions(message, self.joint_names)
        now = context.get_time()
        stopped = now - book[_ARRIVAL] > self._stopped_after
        good = q is not None and np.all(np.isfinite(q))
        if not good:
            self._RefuseMalformed(message, q, book)
        newer = message.utime > book[_LATEST_UTIME]
        # Once commands have stopped, another utime starts a new session (a controller run
        # again counts its time from 0; the last message of the one before stays read).
        restart = stopped and message.utime != book[_LATEST_UTIME]
        take = good and (newer or restart)
        if take and self._TooFar(q, set_point[:n], message.utime, book):
            take = False  # counted and logged; the set-point holds
        if take:
            if book[_LATEST_UTIME] >= 0.0 and newer and not stopped:
                elapsed = (message.utime - book[_LATEST_UTIME]) * 1e-6
                set_point[n:] = (q - set_point[:n]) / elapsed
            else:
                set_point[n:] = 0.0
            set_point[:n] = q
            book[[_LATEST_UTIME, _ARRIVAL, _COUNT]] = (message.utime, now, book[_COUNT] + 1.0)
        elif stopped:
            set_point[n:] = 0.0  # commands stopped: hold the last one

    def _RefuseMalformed(self, message, q, book) -> None:
        """Counts a command that does not give every joint a finite position (q None or not
        finite) by its reason; the subscriber's default (no command yet) is none."""
        if not message.num_joints and not message.joint_name:
            return
        if message.utime == book[_REFUSED_UTIME]:  # counted when first read: no new fault
            return
        fault = MessageFault(message, self.joint_names)
        if q is not None:
            reason = "not finite"
        elif fault.startswith("malformed"):
            reason = "malformed"
        else:
            reason = "a joint missing"
        self._Refuse(reason, message.utime, book, fault)

    def _TooFar(self, q, set_point, utime, book) -> bool:
        """Whether a command q is beyond ``max_step`` of the set-point: then it is refused."""
        if self.max_step is None:
            return False
        far = np.abs(q - set_point) / self.max_step
        if np.all(far <= 1.0):
            return False
        worst = int(np.argmax(far))
        detail = (
            f"{q[worst] - set_point[worst]:.3g} from the set-point at joint "
            f"'{self.joint_names[worst]}' (rad or m), {far[worst]:.3g} × max_step "
            f"{self.max_step[worst]:.3g}"
        )
        self._Refuse("too large a step", utime, book, detail)
        return True

    def _Refuse(self, reason: str, utime, book, detail: str) -> None:
        """Counts a refused command under ``reason`` once per message (it is read again each
        cycle while it is the latest) and logs the first of each reason with ``detail``."""
        if utime == book[_REFUSED_UTIME]:
            return
        book[_REFUSED_UTIME] = utime
        entry = _REFUSED + REFUSALS.index(reason)
        book[entry] += 1.0
        if book[entry] == 1.0:
            _log.warning(
                "robot driver: refused a command (%s): %s; later ones are counted, not logged",
                reason,
                detail,
            )

    def _CalcCommands(self, context, output):
        output.SetFromVector([context.get_discrete_state(self._book).value()[_COUNT]])

    def _CalcRefused(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._book).value()[_REFUSED:])


class RobotStateEncoder(LeafSystem):
    """The robot's [q; v] as the ``lcmt_robot_state`` its driver publishes.

    .. pydrake_system::

        name: RobotStateEncoder
        input_ports:
        - state
        output_ports:
        - message

    Input ports:
        state: [q; v] (rad, m; rad/s, m/s), size 2n.

    Output ports:
        message: Abstract ``lcmt_robot_state``: the joint names, q, and ``utime`` the diagram's
            time (µs).

    Args:
        joint_names: The robot's joint names in position order.
    """

    def __init__(self, joint_names):
        super().__init__()
        self.joint_names = list(joint_names)
        self._state = self.DeclareVectorInputPort("state", 2 * len(self.joint_names))
        self.DeclareAbstractOutputPort(
            "message", lambda: AbstractValue.Make(lcmt_robot_state()), self._CalcMessage
        )

    def _CalcMessage(self, context, output):
        q = self._state.Eval(context)[: len(self.joint_names)]
        output.set_value(MakeRobotStateMessage(self.joint_names, q, context.get_time()))


class RobotDriver(NamedTuple):
    """The driver's Diagram and its parts."""

    diagram: object
    servo: LcmCommandServo
    plant: object  # the dynamic MultibodyPlant, or None for the kinematic robot
    q0: np.ndarray
    lcm: object
    decoder: DroppingSerializer  # the command channel's: ``dropped`` counts what did not decode


def BuildRobotDriver(scenario, *, plant_mode: str = "dynamic", lcm=None) -> RobotDriver:
    """The scenario's simulated robot behind LCM (module docstring).

    Args:
        scenario: A loaded :class:`~vf_drake.scenario.Scenario`: its robot, tool, scene, plant
            settings (time step, PD gains) and LCM settings (``plant.lcm_url``,
            ``state_channel``, ``command_channel``) are used; its plant mode is not.
        plant_mode: ``"dynamic"`` or ``"kinematic"``.
        lcm: A ``DrakeLcm`` to use, or None to open ``scenario.plant.lcm_url``.

    Raises:
        ScenarioError: An unknown plant mode, or an LCM URL that does not open.
    """
    from vf_drake.diagram import AddSimulatedRobot, ControlJointLimits, MakeControlModel
    from vf_drake.errors import format_choices
    from vf_drake.kinematics import joint_names
    from vf_drake.lcm_bus import OpenLcm

    if plant_mode not in DRIVER_PLANT_MODES:
        raise ScenarioError(
            f"the driver's plant must be {format_choices(DRIVER_PLANT_MODES)}; got {plant_mode!r}"
        )
    scenario = copy.copy(scenario)
    scenario.plant = dataclasses.replace(scenario.plant, mode=plant_mode)
    config = scenario.plant
    model = MakeControlModel(scenario)
    names = joint_names(model.plant)
    cycle = config.time_step  # the servo's cycle: state out, commands read
    if lcm is None:
        lcm = OpenLcm(config.lcm_url, "plant.lcm_url")
    builder = DiagramBuilder()
    interface = builder.AddNamedSystem("driver_lcm", LcmInterfaceSystem(lcm))
    decoder = DroppingSerializer(lcmt_robot_state, config.command_channel)  # counts the junk
    commands = builder.AddNamedSystem(
        "driver_lcm.commands", LcmSubscriberSystem(config.command_channel, decoder, interface)
    )
    # The robot's own velocity limits (the controller's are these × rate_scale).
    unscaled = dataclasses.replace(
        scenario, robot=dataclasses.replace(scenario.robot, rate_scale=1.0)
    )
    rate = ControlJointLimits(unscaled, model.plant).rate
    servo = builder.AddNamedSystem(
        "servo",
        LcmCommandServo(
            names,
            model.q0,
            period=cycle,
            control_period=scenario.control_period,
            max_step=MAX_COMMAND_STEPS * rate * scenario.control_period,
        ),
    )
    builder.Connect(commands.get_output_port(), servo.GetInputPort("message"))
    state, _, plant = AddSimulatedRobot(
        builder, scenario, servo.GetOutputPort("set_point"), len(names)
    )
    encoder = builder.AddNamedSystem("state_encoder", RobotStateEncoder(names))
    builder.Connect(state, encoder.GetInputPort("state"))
    publisher = builder.AddNamedSystem(
        "driver_lcm.state",
        LcmPublisherSystem.Make(config.state_channel, lcmt_robot_state, lcm, publish_period=cycle),
    )
    builder.Connect(encoder.GetOutputPort("message"), publisher.get_input_port())
    diagram = builder.Build()
    diagram.set_name(f"{scenario.name or 'robot'}_driver")
    if plant_mode == "dynamic":
        WarnIfServoRings(model.plant, model.q0, config.pd)
    return RobotDriver(diagram, servo, plant, model.q0, lcm, decoder)


def StartRobotDriver(driver: RobotDriver, *, realtime_rate: float = 1.0) -> Simulator:
    """A Simulator of ``driver`` at its start (the robot at q0), initialised and paced."""
    simulator = Simulator(driver.diagram)
    context = simulator.get_mutable_context()
    if driver.plant is not None:
        driver.plant.SetPositions(driver.plant.GetMyMutableContextFromRoot(context), driver.q0)
    simulator.set_target_realtime_rate(realtime_rate)
    simulator.Initialize()
    return simulator


def RunRobotDriver(scenario, *, plant_mode: str = "dynamic", duration=None, say=None) -> dict:
    """Runs the driver at real time for ``duration`` s (None: until interrupted).

    Args:
        scenario, plant_mode: As :func:`BuildRobotDriver`.
        duration: Seconds to run, or None.
        say: Called with a line at the start and one at the end (stderr by default).

    Returns:
        ``{"simulated_s", "wall_s", "commands", "refused", "refusals"}`` (s, s, counts):
        ``refused`` the commands refused, ``refusals`` how many for each reason that had any
        (of :data:`REFUSALS` and :data:`UNDECODED`), e.g. ``{"too large a step": 3}``.

    Raises:
        SimulationError: Drake could not step the simulated robot (its plant diverged, say).
    """
    from vf_drake.simulation import RaisedWhileStepping, StoppedBecause

    say = say or (lambda line: print(line, file=sys.stderr, flush=True))
    driver = BuildRobotDriver(scenario, plant_mode=plant_mode)
    config = scenario.plant
    say(
        f"robot driver: {scenario.name or 'the scenario'}'s robot ({plant_mode}) on LCM "
        f"{config.lcm_url or '(Drake default)'}: state on {config.state_channel}, commands "
        f"from {config.command_channel}" + ("; Ctrl-C stops" if duration is None else "")
    )
    simulator = StartRobotDriver(driver)
    context = simulator.get_context()
    start = time.perf_counter()
    try:
        while duration is None or context.get_time() < duration - 1e-12:
            step = 0.25 if duration is None else min(0.25, duration - context.get_time())
            simulator.AdvanceTo(context.get_time() + step)
    except KeyboardInterrupt:
        pass
    except RuntimeError as e:
        if not RaisedWhileStepping(e):
            raise
        stopped = StoppedBecause(e, plant_mode, context.get_time())
        raise SimulationError(f"robot driver {stopped}") from e
    summary = DriverSummary(driver, context, wall_s=time.perf_counter() - start)
    say(SummaryLine(summary))
    return summary


def DriverSummary(driver: RobotDriver, root_context, *, wall_s: float) -> dict:
    """What the driver did by ``root_context``'s time: :func:`RunRobotDriver`'s result.

    ``refusals`` has the reasons that had any, in the order of :data:`REFUSALS` then
    :data:`UNDECODED`; ``wall_s`` (s) is passed through.
    """
    servo = driver.servo
    servo_context = servo.GetMyContextFromRoot(root_context)
    counts = servo.GetOutputPort("refused").Eval(servo_context)
    pairs = [*zip(REFUSALS, counts), (UNDECODED, driver.decoder.dropped)]
    refusals = {reason: int(n) for reason, n in pairs if n}
    return {
        "simulated_s": root_context.get_time(),
        "wall_s": wall_s,
        "commands": int(servo.GetOutputPort("commands").Eval(servo_context)[0]),
        "refused": sum(refusals.values()),
        "refusals": refusals,
    }


def SummaryLine(summary: dict) -> str:
    """The driver's last line: ``"robot driver: stopped after 2.00 s, 200 commands taken, 150
    refused (100 too large a step, 50 not finite)"`` (no refusals: nothing after "taken")."""
    line = (
        f"robot driver: stopped after {summary['simulated_s']:.2f} s, "
        f"{summary['commands']} commands taken"
    )
    if not summary["refused"]:
        return line
    reasons = ", ".join(f"{n} {reason}" for reason, n in summary["refusals"].items())
    return f"{line}, {summary['refused']} refused ({reasons})"
