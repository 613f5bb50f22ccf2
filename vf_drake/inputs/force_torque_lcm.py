"""A real F/T sensor over LCM: its readings feed the ForceSensor's admittance.

The sensor's driver (or a bridge to it, e.g. from an ATI Net F/T box) publishes
``drake.lcmt_force_torque`` on a channel: ``fx, fy, fz`` (N) and ``tx, ty, tz`` (N·m) in the
sensor's own axes, as the sensor reads them (bias, noise, the handle's weight and all), and
``timestamp``, the sender's clock in microseconds, > 0 and increasing from reading to reading.
:func:`MakeForceTorqueMessage` builds one.

:class:`LcmForceTorqueReceiver` turns the latest message into the
:class:`~vf_drake.inputs.force_sensor.ForceSensor`'s ``reading`` and ``reading_valid``; the
sensor then takes off the payload's weight and the tare (the mean of its first ``tare_time`` of
good readings, within ``tare_stillness`` of each other, and within ``tare_limit``: a hand
resting on the handle is no tare) and maps the rest through the
admittance, as for the simulated sensor. A reading that is missing, stale (no new timestamp for
``timeout``), not finite or beyond the sensor's range makes the input invalid, and the
controller holds (``INPUT_INVALID``) until good readings come again.
"""

import math

import numpy as np
from drake import lcmt_force_torque
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem

from vf_drake.lcm_bus import MessageFreshness, Subscriber


class LcmForceTorqueReceiver(LeafSystem):
    """Decodes the latest ``lcmt_force_torque`` into a reading, valid while it is fresh.

    .. pydrake_system::

        name: LcmForceTorqueReceiver
        input_ports:
        - message
        output_ports:
        - reading
        - reading_valid

    Input ports:
        message: The latest message (abstract ``lcmt_force_torque``), from an
            ``LcmSubscriberSystem``.

    Output ports:
        reading: [tx, ty, tz, fx, fy, fz] (N·m, N) in sensor axes, size 6 — Drake's
            SpatialForce order, torque first; NaN before the first message.
        reading_valid: 1 while the message is fresh (its timestamp changed within
            ``timeout``), else 0; size 1.

    Args:
        period: How often the freshness is recorded (s): the sensor's sample period.
        timeout: Staleness (s of the diagram's time), finite and > 0.

    Raises:
        FixtureError: A period or timeout that is not finite and > 0.
    """

    def __init__(self, *, period: float, timeout: float):
        super().__init__()
        self._message = self.DeclareAbstractInputPort(
            "message", AbstractValue.Make(lcmt_force_torque())
        )
        # The subscriber's default message has timestamp 0: no reading has come.
        self._freshness = MessageFreshness(
            self,
            self._message,
            lambda message: message.timestamp if message.timestamp > 0 else None,
            period=period,
            timeout=timeout,
            what="the F/T reading",
        )
        self.DeclareVectorOutputPort("reading", 6, self._CalcReading)
        self.DeclareVectorOutputPort("reading_valid", 1, self._CalcValid)

    def _CalcReading(self, context, output: BasicVector):
        m = self._message.Eval(context)
        if m.timestamp > 0:
            output.SetFromVector([m.tx, m.ty, m.tz, m.fx, m.fy, m.fz])
        else:
            output.SetFromVector(np.full(6, math.nan))

    def _CalcValid(self, context, output: BasicVector):
        fresh = self._freshness.fresh(context, self._message.Eval(context))
        output.SetFromVector([1.0 if fresh else 0.0])


def MakeForceTorqueMessage(wrench_S, time: float) -> lcmt_force_torque:
    """A reading as a sensor's bridge publishes it.

    Args:
        wrench_S: [tx, ty, tz, fx, fy, fz] (N·m, N) in sensor axes, shape (6,).
        time: The sample time (s, > 0); the message carries it in microseconds.
    """
    tx, ty, tz, fx, fy, fz = (float(v) for v in wrench_S)
    message = lcmt_force_torque()
    message.timestamp = round(time * 1e6)
    message.tx, message.ty, message.tz = tx, ty, tz
    message.fx, message.fy, message.fz = fx, fy, fz
    return message


def AddLcmForceTorque(
    builder,
    sensor,
    lcm,
    *,
    channel: str,
    period: float,
    timeout: float,
    interface=None,
    name: str = "force_lcm",
):
    """Feeds a :class:`~vf_drake.inputs.force_sensor.ForceSensor` built for ``source: lcm``
    from ``lcmt_force_torque`` messages on ``channel``.

    Args:
        builder: The DiagramBuilder holding ``sensor``.
        sensor: The ForceSensor (its ``reading`` and ``reading_valid`` inputs get connected).
        lcm: A ``pydrake.lcm.DrakeLcm``.
        channel: The readings' channel.
        period: The sensor's sample period (s).
        timeout: Staleness of a reading (s).
        interface: An ``LcmInterfaceSystem`` already pumping ``lcm``, or None to add one.
        name: The prefix of the added systems' names.

    Returns:
        The LcmInterfaceSystem pumping ``lcm``.
    """
    if interface is None:
        interface = builder.AddNamedSystem(name, LcmInterfaceSystem(lcm))
    subscriber = builder.AddNamedSystem(
        f"{name}.subscriber", Subscriber(channel, lcmt_force_torque, interface)
    )
    receiver = builder.AddNamedSystem(
        f"{name}.receiver", LcmForceTorqueReceiver(period=period, timeout=timeout)
    )
    builder.Connect(subscriber.get_output_port(), receiver.GetInputPort("message"))
    builder.Connect(receiver.GetOutputPort("reading"), sensor.GetInputPort("reading"))
    builder.Connect(receiver.GetOutputPort("reading_valid"), sensor.GetInputPort("reading_valid"))
    return interface
