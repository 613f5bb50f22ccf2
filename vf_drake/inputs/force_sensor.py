"""ForceSensor: cooperative ("steady hand") admittance control from the handle's F/T sensor.

The paper's robot reads the surgeon's hand through an ATI Nano43 6-axis F/T sensor on the tool
handle (§22.4). A simulated sensor reads the wrench applied at its frame S, with Gaussian noise
and a constant bias in its own axes; a real one sends its readings over LCM
(:mod:`vf_drake.inputs.force_torque_lcm`). Either way the payload's weight (the handle's, which
turns with the sensor) is taken off, the sensor is zeroed (tared) with the hand off the handle,
an admittance maps the reading to the handle's spatial velocity, which is shifted to the task's
command frame C, and a Butterworth low-pass filter removes physiological tremor (8–12 Hz)
before the command reaches the controller.

::

    wrench ──────▶ reading: R_SW, + bias + noise,       ──▶ Butterworth ──▶ user_input
    RandomSource ─▶ − payload weight − tare, admittance, └─ valid ───────▶ user_input_valid
    robot_state ──▶ shift to C
                   (a real sensor: reading, reading_valid in place of wrench and noise)
"""

import math
from typing import NamedTuple

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    LeafSystem,
    ValueProducer,
)
from pydrake.systems.primitives import LinearSystem, RandomSource
from scipy import signal

from vf_drake.checks import finite_positive
from vf_drake.errors import ScenarioError
from vf_drake.geometry import cross3, norm3, twist
from vf_drake.inputs.config import ForceSensorConfig
from vf_drake.inputs.frames import FramePlacement
from vf_drake.kinematics import SetFinitePositions, TaskFrame


def TremorFilter(cutoff_hz: float, order: int, period: float, channels: int = 6) -> LinearSystem:
    """A discrete Butterworth low-pass filter, one per channel, as a Drake LinearSystem.

    Designed with :func:`scipy.signal.butter` (bilinear transform, unit gain at 0 Hz) at the
    sample rate 1/period and applied to each of ``channels`` independent signals.

    Args:
        cutoff_hz: The −3 dB frequency (Hz), below the Nyquist frequency 1/(2·period).
        order: The filter order (1–4).
        period: The sample period (s).
        channels: The vector size filtered.

    Raises:
        ScenarioError: The cut-off is not below the Nyquist frequency.
    """
    nyquist = 0.5 / period
    if not 0 < cutoff_hz < nyquist:
        raise ScenarioError(
            f"field 'input.force.cutoff_hz': must be in (0, {nyquist:g}) Hz (the Nyquist "
            f"frequency of the {period:g} s period); got {cutoff_hz!r}"
        )
    zeros, poles, gain = signal.butter(
        order, cutoff_hz, btype="low", output="zpk", fs=1.0 / period
    )
    A, B, C, D = signal.zpk2ss(zeros, poles, gain)
    eye = np.eye(channels)
    return LinearSystem(
        np.kron(eye, A), np.kron(eye, B), np.kron(eye, C), np.kron(eye, D), time_period=period
    )


class ForceSensorReading(LeafSystem):
    """The F/T sensor's reading and the admittance map, before the tremor filter.

    .. pydrake_system::

        name: ForceSensorReading
        input_ports:
        - wrench (simulated)
        - reading (lcm)
        - reading_valid (lcm)
        - robot_state
        - noise (simulated)
        output_ports:
        - measured_wrench
        - desired_twist
        - valid
        - fault

    Input ports, with a simulated sensor (``config.source`` ``"simulated"``):
        wrench: The wrench applied at the sensor origin, [τ; f] in world axes (N·m, N), size 6.
        noise: Unit Gaussian samples, size 6 (scaled by the noise standard deviations).

    Input ports, with a real sensor (``"lcm"``, see
    :mod:`~vf_drake.inputs.force_torque_lcm`):
        reading: The sensor's raw reading, [τ; f] in sensor axes (N·m, N), size 6.
        reading_valid: 1 while the reading is fresh, else 0; size 1.

    Input ports, both:
        robot_state: True [q; v] of the robot, size 2n (the sensor's and C's poses).

    Output ports:
        measured_wrench: The hand's wrench as the sensor reads it, [τ; f] in sensor axes
            (N·m, N), size 6: the raw reading (applied wrench plus bias and noise, simulated)
            less the payload's weight and the tare.
        desired_twist: The admittance's spatial velocity of the command frame, [ω; v] in world
            (rad/s, m/s), size 6; zero while the reading is invalid.
        valid: 1 while the sensor is tared and its reading fresh, finite and within the
            sensor's range, else 0; size 1.
        fault: Why ``valid`` is 0 (abstract str), or "": taring (how far), the reading stale,
            not finite or beyond the range (which axis, by how much), or the robot state not
            finite.

    The tare is the reading with the hand off the handle: a simulated sensor's at t = 0 (bias
    plus that sample's noise), latched by an initialization event; a real sensor's mean over
    ``config.tare_time`` of good readings that stay within ``config.tare_stillness`` of each
    other, gathered by the update every ``period`` and begun again whenever they spread
    farther, or when their mean is beyond ``config.tare_limit`` — a hand resting on the handle,
    not a bias (the output is invalid until then, and its fault says so).

    Args:
        plant: The controller's plant (its gravity weighs the payload).
        command_frame: The task's command frame C.
        config: A :class:`~vf_drake.inputs.config.ForceSensorConfig`.
        period: The sensor's sample period (s).
    """

    def __init__(self, plant, command_frame: TaskFrame, config: ForceSensorConfig, period: float):
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._sensor = FramePlacement(plant, TaskFrame("ft_sensor", config.sensor_frame))
        self._command = FramePlacement(plant, command_frame)
        self._n = plant.num_positions()
        self._real = config.source == "lcm"
        self._bias = np.r_[config.torque_bias, config.force_bias].astype(float)
        self._sigma = np.r_[[config.torque_noise] * 3, [config.force_noise] * 3]
        self._k_w = config.admittance_angular
        self._k_v = config.admittance_linear
        self._force_dead_band = config.dead_band
        self._torque_dead_band = config.dead_band * 0.01
        self._range = np.r_[[config.torque_range] * 3, [config.force_range] * 3]
        self._tare_enabled = config.tare
        # The payload's weight (N, world) and centre of mass (m, sensor axes); None if weightless.
        self._weight_W = None
        if config.payload_mass > 0:
            self._weight_W = config.payload_mass * plant.gravity_field().gravity_vector()
        self._p_SCm = np.asarray(config.payload_com, dtype=float)

        if self._real:
            self._reading = self.DeclareVectorInputPort("reading", 6)
            self._reading_valid = self.DeclareVectorInputPort("reading_valid", 1)
        else:
            self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self._state = self.DeclareVectorInputPort("robot_state", 2 * self._n)
        if not self._real:  # after robot_state: the simulated sensor's ports keep their order
            self._noise = self.DeclareVectorInputPort("noise", 6)
        # [tare (6); 1 once tared; the readings gathered for it: sum (6), min (6), max (6), count;
        # 1 while the last still mean stands refused; that mean (6), for the fault].
        self._tare = self.DeclareDiscreteState(33)
        self._tare_samples = max(1, round(config.tare_time / period))
        stillness = config.tare_stillness
        self._tare_spread = np.r_[[0.01 * stillness] * 3, [stillness] * 3]
        self._tare_limit = np.r_[[0.01 * config.tare_limit] * 3, [config.tare_limit] * 3]
        # Each output reads one sample: the reading and the sensor's pose are computed once.
        self._measurement = self.DeclareCacheEntry(
            "measurement",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._CalcMeasurement),
            {self.all_input_ports_ticket(), self.discrete_state_ticket(self._tare)},
        )
        self.DeclareVectorOutputPort(
            "measured_wrench", 6, self._CalcMeasured, {self._measurement.ticket()}
        )
        self.DeclareVectorOutputPort(
            "desired_twist", 6, self._CalcTwist, {self._measurement.ticket()}
        )
        self.DeclareVectorOutputPort("valid", 1, self._CalcValid, {self._measurement.ticket()})
        self.DeclareAbstractOutputPort(
            "fault",
            lambda: AbstractValue.Make(""),
            lambda context, output: output.set_value(self._measurement.Eval(context).fault),
            {self._measurement.ticket()},
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._Tare)
        if self._real:
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Tare)

    def _payload_S(self, R_WS):
        """The payload's weight as the sensor feels it, [τ; f] in sensor axes (N·m, N)."""
        f_S = R_WS.T @ self._weight_W
        return twist(cross3(self._p_SCm, f_S), f_S)

    def _Tare(self, context, discrete_state):
        tare = discrete_state.get_mutable_value(self._tare)
        if tare[6] == 1.0:
            return
        if not self._tare_enabled:
            tare[:] = 0.0
        elif self._real:
            compensated, _, fault = self._compensated(context)
            if fault:
                return  # no good reading yet: try again next period
            total, low, high = tare[7:13], tare[13:19], tare[19:25]
            spread = tare[25] > 0.0 and np.any(
                np.maximum(high, compensated) - np.minimum(low, compensated) > self._tare_spread
            )
            if spread:
                tare[26] = 0.0  # a moving hand: the refused still mean is history
            if tare[25] == 0.0 or spread:  # the first reading, or they spread: begin again
                total[:], low[:], high[:], tare[25] = 0.0, compensated, compensated, 0.0
            total += compensated
            np.minimum(low, compensated, out=low)
            np.maximum(high, compensated, out=high)
            tare[25] += 1.0
            if tare[25] < self._tare_samples:
                return
            mean = total / tare[25]
            # A still push is still: more than a sensor's bias is a hand on the handle, which
            # tared would drive the tool against it once let go. Begin again; the fault says so.
            if np.any(np.abs(mean) > self._tare_limit):
                tare[25], tare[26], tare[27:33] = 0.0, 1.0, mean
                return
            tare[:6], tare[26] = mean, 0.0
        else:  # the simulated hand is off the handle at t = 0: the reading's offset alone
            tare[:6] = self._bias + self._sigma * self._noise.Eval(context)
        tare[6] = 1.0

    def _compensated(self, context):
        """(the reading less the payload's weight in sensor axes, R_WS, why the raw reading is
        not good, "" if it is: fresh, finite and within range) at the context's state."""
        # A non-finite robot state (stale over LCM) makes the reading bad: the weight and the
        # axes would be the last good state's.
        state_ok = SetFinitePositions(
            self._plant, self._plant_context, self._state.Eval(context)[: self._n]
        )
        R_WS = self._sensor.X_WF(self._plant_context).rotation().matrix()
        weight = None if self._weight_W is None else self._payload_S(R_WS)
        if self._real:
            raw = np.array(self._reading.Eval(context))
            fresh = self._reading_valid.Eval(context)[0] >= 0.5
        else:
            W = self._wrench.Eval(context)
            raw = twist(R_WS.T @ W[:3], R_WS.T @ W[3:])
            if weight is not None:
                raw += weight  # the simulated handle weighs on the sensor too
            raw += self._bias + self._sigma * self._noise.Eval(context)
            fresh = True
        fault = "" if state_ok else "the robot state is not finite (the sensor's pose is unknown)"
        if not fault and not fresh:
            fault = "no fresh F/T reading (missing or stale)"
        elif not fault and not np.all(np.abs(raw) <= self._range):  # NaN fails it too
            fault = _RangeFault(raw, self._range)
        if weight is not None:
            raw -= weight
        return raw, R_WS, fault

    def _CalcMeasurement(self, context, value: AbstractValue):
        compensated, R_WS, fault = self._compensated(context)
        tare = context.get_discrete_state(self._tare).value()
        if not fault and tare[6] != 1.0:
            fault = (
                f"the F/T sensor is taring ({tare[25]:.0f} of {self._tare_samples} still "
                "readings: hands off the handle)"
            )
            if tare[26]:
                fault += "; " + _TareLimitFault(tare[27:33], self._tare_limit)
        p_WS = self._sensor.X_WF(self._plant_context).translation()
        p_WC = self._command.X_WF(self._plant_context).translation()
        value.set_value(_Measurement(compensated - tare[:6], R_WS, p_WC - p_WS, not fault, fault))

    def _CalcMeasured(self, context, output: BasicVector):
        output.SetFromVector(self._measurement.Eval(context).wrench_S)

    def _CalcValid(self, context, output: BasicVector):
        output.SetFromVector([1.0 if self._measurement.Eval(context).valid else 0.0])

    def _CalcTwist(self, context, output: BasicVector):
        measured, R_WS, p_SC_W, valid, _ = self._measurement.Eval(context)
        if not valid:
            # Zero, not NaN: the filter downstream must stay finite through a dropout.
            output.SetFromVector(np.zeros(6))
            return
        tau_W = R_WS @ _dead_band(measured[:3], self._torque_dead_band)
        f_W = R_WS @ _dead_band(measured[3:], self._force_dead_band)
        omega = self._k_w * tau_W
        v_S = self._k_v * f_W
        # The handle S moves at [ω; v_S]; the command frame C, rigidly attached, at v_S + ω × p_SC.
        output.SetFromVector(twist(omega, v_S + cross3(omega, p_SC_W)))


class _Measurement(NamedTuple):
    """One sample of the sensor, as its outputs read it (a cache entry of the context).

    Attributes:
        wrench_S: The hand's wrench in sensor axes, [τ; f] (N·m, N), shape (6,).
        R_WS: The sensor's orientation in world, shape (3, 3).
        p_SC_W: From the sensor's origin to the command frame's, in world (m), shape (3,).
        valid: Tared, and the raw reading fresh, finite and within range.
        fault: Why it is not valid ("" if it is).
    """

    wrench_S: np.ndarray
    R_WS: np.ndarray
    p_SC_W: np.ndarray
    valid: bool
    fault: str


#: The F/T reading's axes, in its [τ; f] order, and their units.
_AXES = (("tx", "N·m"), ("ty", "N·m"), ("tz", "N·m"), ("fx", "N"), ("fy", "N"), ("fz", "N"))


def _RangeFault(raw: np.ndarray, limit: np.ndarray) -> str:
    """Why a raw reading is not finite or beyond the sensor's range, naming the first axis."""
    if not np.all(np.isfinite(raw)):
        i = int(np.flatnonzero(~np.isfinite(raw))[0])
        return f"the F/T reading is not finite ({_AXES[i][0]} {raw[i]})"
    i = int(np.argmax(np.abs(raw) / limit))
    name, unit = _AXES[i]
    return (
        f"the F/T reading is beyond the sensor's range ({name} {raw[i]:.4g} {unit}, range "
        f"±{limit[i]:g} {unit})"
    )


def _TareLimitFault(mean: np.ndarray, limit: np.ndarray) -> str:
    """Why a still mean was not taken as the tare: its largest axis against the limit (forces;
    torques at 0.01 × the limit), and the ``tare_limit`` that would take it."""
    over = np.abs(mean) / limit
    i = int(np.argmax(over))
    name, unit = _AXES[i]
    scale = "" if i >= 3 else f": tare_limit {limit[3]:g} N × 0.01 m"
    needed = math.ceil(round(over[i] * limit[3] * 100.0, 6)) / 100.0  # up to 0.01 N
    if needed * limit[i] / limit[3] < abs(mean[i]):  # the rounding fell short: take the next
        needed += 0.01
    return (
        f"the still reading {name} {mean[i]:.4g} {unit} is more than a tare takes (±{limit[i]:g} "
        f"{unit}{scale}): a hand on the handle? Take it off, or if that is the sensor's own "
        f"offset or the handle's weight, input.force.tare_limit ≥ {needed:g} takes it"
    )


class ForceSensor(Diagram):
    """Cooperative admittance control: handle wrench → filtered desired velocity of C.

    .. pydrake_system::

        name: ForceSensor
        input_ports:
        - wrench (simulated)
        - reading (lcm)
        - reading_valid (lcm)
        - robot_state
        output_ports:
        - user_input
        - user_input_valid
        - measured_wrench
        - user_input_fault

    Input ports, with a simulated sensor (``config.source`` ``"simulated"``):
        wrench: The wrench the hand applies at the sensor frame's origin, [τ; f] in world axes
            (N·m, N), size 6 (e.g. :class:`~vf_drake.inputs.surgeon.HandOnHandle`'s output).

    Input ports, with a real sensor (``"lcm"``; :func:`~vf_drake.inputs.force_torque_lcm.\
AddLcmForceTorque` connects them):
        reading: The sensor's raw reading, [τ; f] in sensor axes (N·m, N), size 6.
        reading_valid: 1 while the reading is fresh, else 0; size 1.

    Input ports, both:
        robot_state: True [q; v] of the robot, size 2n.

    Output ports:
        user_input: The desired spatial velocity of the task's command frame, [ω; v] in world
            (rad/s, m/s), size 6: ω = k_ω τ and v = k_v f + ω × p_SC (admittance at the handle,
            shifted to C), low-pass filtered (Butterworth, ``cutoff_hz``).
        user_input_valid: 1 while the sensor is tared and the reading fresh, finite and within
            range, else 0 (the robot holds), size 1.
        measured_wrench: The hand's wrench as read, [τ; f] in sensor axes, less the payload's
            weight and the tare (N·m, N), size 6.
        user_input_fault: Why ``user_input_valid`` is 0 (abstract str), or "": for the
            controller's ``user_input_fault``, which names it in the hold's report.

    The sensor samples, and the filter runs, once per ``period`` (``config.sample_period`` in
    a scenario), whatever the control period.

    Args:
        plant: The controller's plant (it must have ``config.sensor_frame``).
        command_frame: The task's command frame.
        config: A :class:`~vf_drake.inputs.config.ForceSensorConfig`.
        period: The sample period (s).

    Raises:
        ModelError: The plant has no frame ``config.sensor_frame``.
        ScenarioError: The filter's cut-off is not below the Nyquist frequency.
    """

    def __init__(self, plant, command_frame: TaskFrame, config: ForceSensorConfig, period: float):
        super().__init__()
        finite_positive(period, "the force sensor's period", "s", error=ScenarioError)
        self.config = config
        builder = DiagramBuilder()
        reading = builder.AddNamedSystem(
            "reading", ForceSensorReading(plant, command_frame, config, period)
        )
        if config.source == "lcm":
            builder.ExportInput(reading.GetInputPort("reading"), "reading")
            builder.ExportInput(reading.GetInputPort("reading_valid"), "reading_valid")
        else:
            noise = builder.AddNamedSystem(
                "noise", RandomSource(RandomDistribution.kGaussian, 6, period)
            )
            builder.Connect(noise.get_output_port(), reading.GetInputPort("noise"))
            builder.ExportInput(reading.GetInputPort("wrench"), "wrench")
        tremor_filter = builder.AddNamedSystem(
            "tremor_filter", TremorFilter(config.cutoff_hz, config.filter_order, period)
        )
        builder.Connect(reading.GetOutputPort("desired_twist"), tremor_filter.get_input_port())
        builder.ExportInput(reading.GetInputPort("robot_state"), "robot_state")
        builder.ExportOutput(tremor_filter.get_output_port(), "user_input")
        builder.ExportOutput(reading.GetOutputPort("valid"), "user_input_valid")
        builder.ExportOutput(reading.GetOutputPort("measured_wrench"), "measured_wrench")
        builder.ExportOutput(reading.GetOutputPort("fault"), "user_input_fault")
        builder.BuildInto(self)


def _dead_band(x: np.ndarray, width: float) -> np.ndarray:
    """x shrunk toward zero by ``width`` in magnitude (zero inside the band)."""
    if width <= 0:
        return x
    length = norm3(x)
    if length <= width:
        return np.zeros(3)
    return x * ((length - width) / length)
