"""A real robot over LCM: its joint state in, the controller's position command out.

A robot's driver (or a bridge to it) publishes ``drake.lcmt_robot_state`` — joint names and
positions — on a state channel; :class:`LcmRobotStateReceiver` turns the latest message into
the controller's ``robot_state`` [q; v] in the plant's joint order, matched by name.
:class:`LcmRobotCommandPublisher` publishes the controller's ``joint_position_command`` as an
``lcmt_robot_state`` on a command channel once per control period. :func:`AddLcmRobot` wires
both to a :class:`~vf_drake.controller.VirtualFixtureController`. ``lcmt_robot_state`` carries
positions as float32: a resolution of 6e-8 of the value (0.03 µm at 0.3 m).

Safety, in two layers:

* a missing, malformed (a joint of the plant absent, a name twice, the counts disagreeing),
  non-finite or stale state (no new ``utime`` for ``timeout``) reads as NaN, on which the
  controller holds (``NON_FINITE``) and latches its last command; the receiver's ``fault``
  says which (the joint, the age), and the controller's hold report names it;
* the publisher sends a command only while the state is good and the command is within
  ``max_step`` of the measured position, joint by joint, so a command not computed from the
  robot's own state (the controller's default before ``Initialize``, on a forced publish, say)
  is not sent; the robot's driver keeps its last command, as drivers do when commands stop.

The controller takes its first command from the state it reads at ``Simulator.Initialize()``
and refuses to start without one: call :meth:`LcmRobot.ReceiveFirstState` first.
"""

import math
import time
from typing import NamedTuple

import numpy as np
from drake import lcmt_robot_state
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem

from vf_drake.errors import FixtureError
from vf_drake.kinematics import joint_names
from vf_drake.lcm_bus import MessageFreshness, Subscriber

#: Default channels.
STATE_CHANNEL, COMMAND_CHANNEL = "VF_ROBOT_STATE", "VF_ROBOT_COMMAND"

#: The command goes out this fraction of a period after its tick.
PUBLISH_DELAY = 1e-3


class LcmRobotStateReceiver(LeafSystem):
    """Decodes the latest ``lcmt_robot_state`` into [q; v], NaN unless it is good and fresh.

    .. pydrake_system::

        name: LcmRobotStateReceiver
        input_ports:
        - message
        output_ports:
        - robot_state
        - state_time
        - fault

    Input ports:
        message: The latest message (abstract ``lcmt_robot_state``), from an
            ``LcmSubscriberSystem``.

    Output ports:
        robot_state: [q; 0] (rad, m) in the plant's joint order, size 2n (the message has no
            velocities; the controller reads q alone); all NaN if no good message is fresh.
        state_time: The message's ``utime`` in seconds, or −∞ before the first; size 1.
        fault: Why ``robot_state`` is NaN (abstract str), or "" while it is good: no state
            yet, stale (for how long, and how far apart the last two came), malformed, a joint
            missing, or a joint not finite (which). For the controller's ``robot_state_fault``.

    Args:
        joint_names: The plant's joint names in position order (``kinematics.joint_names``).
        period: How often the freshness is recorded (s): the control period.
        timeout: A message whose ``utime`` has not changed for longer than this (s of the
            diagram's time) is stale; > 0.
        channel: The state channel, for ``fault``.
    """

    def __init__(
        self, joint_names: list[str], *, period: float, timeout: float, channel: str = ""
    ):
        super().__init__()
        self.joint_names = list(joint_names)
        self.channel = channel
        self.timeout = float(timeout)
        n = len(self.joint_names)
        self._message = self.DeclareAbstractInputPort(
            "message", AbstractValue.Make(lcmt_robot_state())
        )
        # The subscriber's default message has no joints: no state has come.
        self._freshness = MessageFreshness(
            self,
            self._message,
            lambda message: message.utime if message.num_joints else None,
            period=period,
            timeout=self.timeout,
            what="the robot state",
        )
        self.DeclareVectorOutputPort("robot_state", 2 * n, self._CalcState)
        self.DeclareVectorOutputPort("state_time", 1, self._CalcTime)
        self.DeclareAbstractOutputPort("fault", lambda: AbstractValue.Make(""), self._CalcFault)

    def positions(self, message) -> np.ndarray | None:
        """q in the plant's order from a message (:func:`MessagePositions`)."""
        return MessagePositions(message, self.joint_names)

    def Fault(self, context) -> str:
        """The ``fault`` output's value: why the state is not good, or ""."""
        message = self._message.Eval(context)
        on = f" on '{self.channel}'" if self.channel else ""
        if _NoneCame(message):
            return f"no robot state{on} yet"
        if not self._freshness.fresh(context, message):
            return f"the robot state{on} is stale: {self._freshness.Staleness(context)}"
        fault = MessageFault(message, self.joint_names)
        return f"the robot state{on}: {fault}" if fault else ""

    def _CalcFault(self, context, output):
        output.set_value(self.Fault(context))

    def _CalcState(self, context, output: BasicVector):
        message = self._message.Eval(context)
        q = self.positions(message) if self._freshness.fresh(context, message) else None
        value = output.get_mutable_value()
        n = len(self.joint_names)
        value[:n] = q if q is not None else math.nan
        value[n:] = 0.0 if q is not None else math.nan

    def _CalcTime(self, context, output: BasicVector):
        message = self._message.Eval(context)
        output.SetFromVector([message.utime * 1e-6 if message.num_joints else -math.inf])


class LcmRobotCommandPublisher(LeafSystem):
    """Publishes ``joint_position_command`` as ``lcmt_robot_state``, once per period, when safe.

    .. pydrake_system::

        name: LcmRobotCommandPublisher
        input_ports:
        - joint_position_command
        - robot_state

    Input ports:
        joint_position_command: The controller's q_cmd (rad, m), size n.
        robot_state: The measured [q; v] the controller reads (NaN when not good), size 2n.

    A period's command is sent only if the measured q and q_cmd are finite and
    |q_cmd − q| ≤ ``max_step`` joint by joint; :attr:`published` and :attr:`withheld` count
    the periods each way (diagnostics on the system, not in the Context: a publish event cannot
    write state; with one context per robot, as a bridge has).

    Args:
        lcm: The ``DrakeLcm`` to publish on.
        channel: The command channel.
        joint_names: The plant's joint names in position order.
        period: The control period (s); each tick's command goes out
            :data:`PUBLISH_DELAY` of a period after it.
        max_step: The largest |q_cmd − q| per joint (rad or m), shape (n,), > 0.
    """

    def __init__(self, lcm, channel: str, joint_names, *, period: float, max_step):
        super().__init__()
        n = len(joint_names)
        self.max_step = np.broadcast_to(np.asarray(max_step, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(self.max_step) & (self.max_step > 0)):
            raise FixtureError(f"max_step must be finite and > 0 per joint; got {max_step}")
        self._lcm, self.channel = lcm, channel
        self.joint_names = list(joint_names)
        self.published = self.withheld = 0
        self._command = self.DeclareVectorInputPort("joint_position_command", n)
        self._state = self.DeclareVectorInputPort("robot_state", 2 * n)
        # A publish at the tick's own time would run before the tick's update (Drake publishes
        # at the end of the step that reaches a time, and updates at the start of the next):
        # just after it, the command is this tick's.
        self.DeclarePeriodicPublishEvent(period, PUBLISH_DELAY * period, self._Publish)
        self.DeclareForcedPublishEvent(self._Publish)  # ForcedPublish: the same, now

    def _Publish(self, context):
        n = len(self.joint_names)
        command = self._command.Eval(context)
        q = self._state.Eval(context)[:n]
        step = np.abs(command - q)
        if not (np.all(np.isfinite(step)) and np.all(step <= self.max_step)):
            self.withheld += 1
            return
        message = lcmt_robot_state()
        message.utime = round(context.get_time() * 1e6)
        message.num_joints = n
        message.joint_name = self.joint_names
        message.joint_position = command.tolist()
        self._lcm.Publish(self.channel, message.encode())
        self.published += 1


def MessagePositions(message, joint_names) -> np.ndarray | None:
    """The positions of ``joint_names`` (in that order) from an ``lcmt_robot_state``, matched
    by name; None if a joint is missing or the message is malformed (a name twice, the counts
    disagreeing). The values may still be non-finite."""
    return _Decode(message, joint_names)[0]


def MessageFault(message, joint_names) -> str:
    """What is wrong with an ``lcmt_robot_state`` for ``joint_names`` ("" if nothing): its
    counts disagree, a name is twice, a joint is missing, or a joint is not finite."""
    q, fault = _Decode(message, joint_names)
    if fault or np.all(np.isfinite(q)):
        return fault
    bad = [f"'{joint_names[i]}' {q[i]}" for i in np.flatnonzero(~np.isfinite(q))]
    return "not finite: " + ", ".join(bad)


def _Quoted(names) -> str:
    return ", ".join(f"'{name}'" for name in names)


def _NoneCame(message) -> bool:
    """Whether ``message`` is the subscriber's default: no message has come."""
    return not message.num_joints and not message.joint_name


def _Decode(message, joint_names) -> tuple[np.ndarray | None, str]:
    """(q or None, why None: "" if q is there)."""
    names = list(message.joint_name)
    if message.num_joints != len(names) or len(message.joint_position) != len(names):
        return None, (
            f"malformed: num_joints {message.num_joints}, {len(names)} names, "
            f"{len(message.joint_position)} positions"
        )
    index = {name: i for i, name in enumerate(names)}
    if len(index) != len(names):
        twice = sorted({name for name in names if names.count(name) > 1})
        return None, f"malformed: {_Quoted(twice)} named twice"
    missing = [name for name in joint_names if name not in index]
    if missing:
        return None, f"{_Quoted(missing)} missing (it names {_Quoted(names) or 'none'})"
    values = message.joint_position
    return np.array([values[index[name]] for name in joint_names], dtype=float), ""


def MakeRobotStateMessage(names, q, time: float) -> lcmt_robot_state:
    """A state message as a robot's bridge publishes it (names (n,), q (n,), time (s))."""
    message = lcmt_robot_state()
    message.utime = round(time * 1e6)
    message.num_joints = len(names)
    message.joint_name = list(names)
    message.joint_position = [float(v) for v in q]
    return message


class LcmRobot(NamedTuple):
    """The systems :func:`AddLcmRobot` adds, the state channel and the ``DrakeLcm`` they use."""

    subscriber: LcmSubscriberSystem
    receiver: LcmRobotStateReceiver
    publisher: LcmRobotCommandPublisher
    state_channel: str
    lcm: object

    def ReceiveFirstState(self, root_context, timeout: float = 1.0) -> np.ndarray:
        """Handles the LCM until a good state message has come, and puts it in the
        subscriber's state in ``root_context`` (a message waits for the simulation's first
        step otherwise), so that ``Simulator.Initialize()`` starts from it.

        Returns:
            q (rad, m), shape (n,).

        Raises:
            FixtureError: No good message within ``timeout`` (s, wall time).
        """
        deadline = time.monotonic() + timeout
        context = self.subscriber.GetMyMutableContextFromRoot(root_context)
        while True:
            self.lcm.HandleSubscriptions(10)
            self.subscriber.ExecuteForcedEvents(context)  # the latest message into its state
            message = self.subscriber.get_output_port().Eval(context)
            q = self.receiver.positions(message)
            if q is not None and np.all(np.isfinite(q)):
                return q
            if time.monotonic() > deadline:
                if _NoneCame(message):
                    why = "none came (is the robot's driver running, on this URL and channel?)"
                else:
                    why = f"the last one: {MessageFault(message, self.receiver.joint_names)}"
                raise FixtureError(
                    f"no good robot state on '{self.state_channel}' at LCM "
                    f"{self.lcm.get_lcm_url()} within {timeout:g} s: {why}"
                )


def AddLcmRobot(
    builder,
    controller,
    lcm,
    *,
    state_channel: str = STATE_CHANNEL,
    command_channel: str = COMMAND_CHANNEL,
    timeout: float | None = None,
    max_step_factor: float = 5.0,
    interface=None,
    name: str = "robot_lcm",
):
    """Connects ``controller`` to a robot over LCM (module docstring).

    Args:
        builder: The DiagramBuilder holding ``controller``.
        controller: A :class:`~vf_drake.controller.VirtualFixtureController`.
        lcm: A ``pydrake.lcm.DrakeLcm``.
        state_channel, command_channel: The channels.
        timeout: Staleness of the state (s); three control periods by default.
        max_step_factor: max_step = this × the joint rate limits × the control period (a
            tick's step is at most one rate-limited period; the margin is the servo's lag).
        interface: An ``LcmInterfaceSystem`` already pumping ``lcm`` (e.g. from
            ``AddLcmMaster``), or None to add one.
        name: The prefix of the added systems' names.

    Returns:
        The :class:`LcmRobot` of the added systems.
    """
    h = controller.control_period
    plant = controller.problem.plant
    names = joint_names(plant)
    if interface is None:
        interface = builder.AddNamedSystem(name, LcmInterfaceSystem(lcm))
    subscriber = builder.AddNamedSystem(
        f"{name}.subscriber",
        Subscriber(state_channel, lcmt_robot_state, interface),
    )
    receiver = builder.AddNamedSystem(
        f"{name}.receiver",
        LcmRobotStateReceiver(
            names,
            period=h,
            timeout=3.0 * h if timeout is None else timeout,
            channel=state_channel,
        ),
    )
    max_step = max_step_factor * controller.problem.joint_limits.rate * h
    publisher = builder.AddNamedSystem(
        f"{name}.publisher",
        LcmRobotCommandPublisher(lcm, command_channel, names, period=h, max_step=max_step),
    )
    builder.Connect(subscriber.get_output_port(), receiver.GetInputPort("message"))
    state = receiver.GetOutputPort("robot_state")
    builder.Connect(state, controller.GetInputPort("robot_state"))
    builder.Connect(receiver.GetOutputPort("fault"), controller.GetInputPort("robot_state_fault"))
    builder.Connect(state, publisher.GetInputPort("robot_state"))
    builder.Connect(
        controller.GetOutputPort("joint_position_command"),
        publisher.GetInputPort("joint_position_command"),
    )
    return LcmRobot(subscriber, receiver, publisher, state_channel, lcm)
