"""What every LCM connection shares: the URL check, opening the bus, subscribing, and message
freshness.

A real robot (:mod:`vf_drake.robot_lcm`), a real master and a real F/T sensor
(:mod:`vf_drake.inputs`) all come in over LCM. Each names its URL in the scenario, is opened by
:func:`OpenLcm` (a bad URL fails with one line naming the field), subscribes with
:func:`Subscriber` (a message that does not decode is dropped, not raised out of the
simulator), and ages its messages with a :class:`MessageFreshness`: a message whose stamp has
not changed for longer than a timeout is stale, and its reader reports it invalid so that the
controller holds.
"""

import ipaddress
import logging
import math
import struct
import urllib.parse

import numpy as np
from pydrake.systems.lcm import LcmSubscriberSystem, PySerializer

from vf_drake.checks import finite_positive
from vf_drake.errors import ScenarioError, format_choices

_log = logging.getLogger("vf_drake")

#: The LCM providers a URL may name (``udpm://239.255.76.67:7667``, ``memq://``, ...).
LCM_PROVIDERS = ("udpm", "mpudpm", "memq", "file", "tcpq")

#: The options LCM's UDP multicast provider reads (it warns of any other on stderr, and opens).
UDPM_OPTIONS = ("ttl", "recv_buf_size")

#: The provider that reaches only its own process: no robot or master in another can use it.
IN_PROCESS_PROVIDER = "memq"


def lcm_url(fail, name: str, value: str) -> None:
    """An LCM URL with a known provider, or empty (Drake's default, UDP multicast).

    LCM answers an unknown provider with a message on stderr and a bus that never delivers:
    checked here so that a typo fails on load.
    """
    if not isinstance(value, str) or (value and value.partition("://")[0] not in LCM_PROVIDERS):
        fail(
            name,
            f"its scheme must be {format_choices(LCM_PROVIDERS)} (udpm://239.255.76.67:7667, "
            f"say); got {value!r}",
        )
    if value.startswith("udpm://"):
        problem = _UdpmProblem(value)
        if problem:
            fail(name, f"{problem} (udpm://239.255.76.67:7667, say); got {value!r}")


def _UdpmProblem(url: str) -> str:
    """What LCM's UDP multicast provider would refuse in ``url`` (on stderr only, leaving a bus
    that never delivers), or ""."""
    parts = urllib.parse.urlsplit(url)
    try:
        address = ipaddress.ip_address(parts.hostname or "")
    except ValueError:
        return "its host must be an IPv4 multicast address"
    if address.version != 4 or not address.is_multicast:
        return "its host must be an IPv4 multicast address (224.0.0.0 to 239.255.255.255)"
    try:
        port = parts.port  # None when absent
    except ValueError:  # not a number, or beyond 65535
        port = None
    if not port:
        return "its port must be given, from 1 to 65535"
    for option, values in urllib.parse.parse_qs(parts.query, keep_blank_values=True).items():
        if option not in UDPM_OPTIONS:
            return f"its option {option!r} must be {format_choices(UDPM_OPTIONS)}"
        if option == "ttl" and not (values[-1].isdigit() and int(values[-1]) <= 255):
            return "its ttl must be an integer from 0 to 255"
        if option == "recv_buf_size" and not values[-1].isdigit():
            return "its recv_buf_size must be a whole number of bytes"
    return ""


def in_process(url: str) -> bool:
    """Whether ``url`` is LCM's in-process queue (``memq://``), which no other process reaches."""
    return url.partition("://")[0] == IN_PROCESS_PROVIDER


def OpenLcm(url: str, field_name: str):
    """A ``DrakeLcm`` on ``url`` (empty: Drake's default).

    Raises:
        ScenarioError: The bus cannot be opened (a bad URL, or no multicast route); the
            message names ``field_name``.
    """
    from pydrake.lcm import DrakeLcm

    try:
        return DrakeLcm(url) if url else DrakeLcm()
    except RuntimeError as e:
        where = url or "Drake's default"
        raise ScenarioError(f"field '{field_name}': cannot open LCM at {where}: {e}") from None


class DroppingSerializer(PySerializer):
    """Drake's serializer of a Python LCM type, except that a message that does not decode as
    that type (another type on the channel, a truncated or corrupt datagram) is dropped.

    Drake's own raises the decode error out of ``Simulator.AdvanceTo``, so one stray datagram
    would stop the controller. Dropped, the subscriber keeps its last message, which then ages
    (:class:`MessageFreshness`): the reader holds once it is stale, and a good message resumes.
    The first drop is logged (the ``vf_drake`` logger, a warning); ``dropped`` counts them all.

    Args:
        lcm_type: The lcmgen Python class, e.g. ``drake.lcmt_robot_state``.
        channel: The channel, for the log.
    """

    def __init__(self, lcm_type, channel: str):
        super().__init__(lcm_type)
        self.channel = channel
        self.dropped = 0

    def Deserialize(self, buffer, abstract_value):
        try:
            message = self._lcm_type.decode(buffer)
        except (ValueError, struct.error, IndexError) as e:  # lcmgen's decode errors
            self.dropped += 1
            if self.dropped == 1:
                _log.warning(
                    "%s: dropped a %d-byte message that is not a %s (%s); later drops are "
                    "counted, not logged",
                    self.channel,
                    len(buffer),
                    self._lcm_type.__name__,
                    e,
                )
            return
        abstract_value.set_value(message)


def Subscriber(channel: str, lcm_type, interface) -> LcmSubscriberSystem:
    """An ``LcmSubscriberSystem`` of ``lcm_type`` on ``channel`` that drops a message it cannot
    decode (:class:`DroppingSerializer`) instead of raising out of the simulator."""
    return LcmSubscriberSystem(channel, DroppingSerializer(lcm_type, channel), interface)


class MessageFreshness:
    """Whether the latest message on a system's input is fresh: its stamp changed lately.

    Declares on ``system`` one discrete state, [the last stamp seen, the diagram time it first
    appeared (s), the time the stamp before it did], and a periodic update that records it. A
    message is fresh when its stamp differs from the recorded one (it arrived since the last
    record) or appeared at most ``timeout`` ago.

    Args:
        system: The LeafSystem reading the messages (in its constructor).
        message_port: Its abstract input port of the latest message.
        stamp: ``stamp(message)``: the message's sender time (any unit), or None for the
            subscriber's default message (none has arrived).
        period: How often the stamp is recorded (s), finite and > 0.
        timeout: The staleness timeout (s of diagram time), finite and > 0.
        what: What the messages are, for the error message ("the robot state").

    Raises:
        FixtureError: A period or timeout that is not finite and > 0.
    """

    def __init__(self, system, message_port, stamp, *, period: float, timeout: float, what: str):
        for name, value in (("period", period), ("timeout", timeout)):
            finite_positive(value, f"{what}'s {name}", "s")
        self._port = message_port
        self._stamp = stamp
        self.timeout = float(timeout)
        self._seen = system.DeclareDiscreteState(np.array([math.nan, -math.inf, -math.inf]))
        system.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Record)

    def fresh(self, context, message) -> bool:
        """Whether ``message`` (the port's value in ``context``) is fresh."""
        value = self._stamp(message)
        if value is None:
            return False
        last, since, _ = context.get_discrete_state(self._seen).value()
        if value != last:
            return True
        return context.get_time() - since <= self.timeout

    def Staleness(self, context) -> str:
        """Why a message that is not fresh is stale, for a hold's report: e.g. "no new message
        for 12 ms (the timeout is 3 ms; the last two came 10 ms apart)"."""
        _, since, before = context.get_discrete_state(self._seen).value()
        line = (
            f"no new message for {(context.get_time() - since) * 1e3:.3g} ms (the timeout is "
            f"{self.timeout * 1e3:.3g} ms"
        )
        if math.isfinite(before):
            line += f"; the last two came {(since - before) * 1e3:.3g} ms apart"
        return line + ")"

    def _Record(self, context, discrete_state):
        value = self._stamp(self._port.Eval(context))
        seen = discrete_state.get_mutable_value(self._seen)
        if value is not None and value != seen[0]:
            seen[:] = (value, context.get_time(), seen[1])
