"""Scenario settings of the input sources and of the simulated surgeon (SI units)."""

from dataclasses import dataclass, field

from vf_drake.checks import non_negative, positive, vector
from vf_drake.errors import format_choices

#: The values of ``--input`` and of a scenario's ``input.source``.
INPUT_SOURCES = ("script", "force", "joystick", "master")
MASTER_SOURCES = ("simulated", "lcm")


@dataclass
class ForceSensorConfig:
    """Cooperative ("steady hand") admittance control from the handle's 6-axis F/T sensor.

    Attributes:
        admittance_linear: Desired speed per newton of handle force ((m/s)/N).
        admittance_angular: Desired angular speed per N·m of handle torque ((rad/s)/(N·m)).
        cutoff_hz: Cut-off of the low-pass tremor filter (Hz), below the 8–12 Hz tremor band.
        filter_order: Order of the Butterworth tremor filter (1–4).
        force_noise: Standard deviation of the sensor's force noise (N).
        torque_noise: Standard deviation of the sensor's torque noise (N·m).
        force_bias: Constant force offset of the sensor (N), shape (3,).
        torque_bias: Constant torque offset of the sensor (N·m), shape (3,).
        tare: Subtract the reading of the first sample (the sensor is zeroed at start).
        dead_band: Forces below this magnitude (N) command no motion; torques below
            dead_band × 0.01 m likewise.
    """

    admittance_linear: float = 0.004
    admittance_angular: float = 0.5
    cutoff_hz: float = 2.0
    filter_order: int = 2
    force_noise: float = 0.005
    torque_noise: float = 2.0e-5
    force_bias: list[float] = field(default_factory=lambda: [0.02, -0.01, 0.03])
    torque_bias: list[float] = field(default_factory=lambda: [1e-4, 0.0, -1e-4])
    tare: bool = True
    dead_band: float = 0.0


@dataclass
class JoystickConfig:
    """A gamepad read from Meshcat (the browser Gamepad API), with sliders as a fallback.

    Attributes:
        max_speed: Tool speed at full deflection (m/s).
        max_angular_speed: Tool angular speed at full deflection (rad/s).
        dead_zone: Deflections below this fraction of full scale command nothing.
        pause_button: Gamepad button that pauses and resumes (toggles the validity flag).
        relax_button: Gamepad button held for the explicit "relax constraints" action.
        poll_period: How often the gamepad is read (s).
    """

    max_speed: float = 0.01
    max_angular_speed: float = 0.5
    dead_zone: float = 0.08
    pause_button: int = 0
    relax_button: int = 1
    poll_period: float = 0.01


@dataclass
class MasterConfig:
    """A master device whose pose increments drive the slave tool.

    Attributes:
        source: ``"simulated"`` (a second device in the diagram, driven by the surgeon) or
            ``"lcm"`` (poses from LCM messages, so that a real master can connect).
        scale: Slave motion per unit of master motion (motion scaling, e.g. 0.2 = 5:1).
        angular_scale: Slave rotation per unit of master rotation.
        lcm_url: The LCM URL (``memq://`` in tests).
        channel: The LCM channel carrying the master pose.
        timeout: Poses older than this (s) make the input stale.
        clutch: Start with the clutch engaged (motion passes) — false starts disengaged.
    """

    source: str = "simulated"
    scale: float = 0.2
    angular_scale: float = 1.0
    lcm_url: str = "memq://"
    channel: str = "VF_MASTER_POSE"
    timeout: float = 0.1
    clutch: bool = True


@dataclass
class InputConfig:
    """Which source feeds the controller's user-input port, and its settings."""

    source: str = "script"
    force: ForceSensorConfig = field(default_factory=ForceSensorConfig)
    joystick: JoystickConfig = field(default_factory=JoystickConfig)
    master: MasterConfig = field(default_factory=MasterConfig)

    def check(self, fail) -> None:
        """Calls ``fail(field, message)`` on the first bad value."""
        if self.source not in INPUT_SOURCES:
            fail("input.source", f"must be {format_choices(INPUT_SOURCES)}; got {self.source!r}")
        f = self.force
        for name in ("admittance_linear", "admittance_angular", "cutoff_hz"):
            positive(fail, f"input.force.{name}", getattr(f, name))
        if not 1 <= f.filter_order <= 4:
            fail("input.force.filter_order", f"must be 1 to 4; got {f.filter_order}")
        for name in ("force_noise", "torque_noise", "dead_band"):
            non_negative(fail, f"input.force.{name}", getattr(f, name))
        for name in ("force_bias", "torque_bias"):
            vector(fail, f"input.force.{name}", getattr(f, name))
        j = self.joystick
        for name in ("max_speed", "max_angular_speed", "poll_period"):
            positive(fail, f"input.joystick.{name}", getattr(j, name))
        if not 0 <= j.dead_zone < 1:
            fail("input.joystick.dead_zone", f"must be in [0, 1); got {j.dead_zone}")
        m = self.master
        if m.source not in MASTER_SOURCES:
            fail(
                "input.master.source",
                f"must be {format_choices(MASTER_SOURCES)}; got {m.source!r}",
            )
        for name in ("scale", "angular_scale", "timeout"):
            positive(fail, f"input.master.{name}", getattr(m, name))


@dataclass
class SurgeonConfig:
    """The simulated surgeon: what the hand does on top of the task's intent.

    The default tremor is 50 µm RMS per axis in the 8–12 Hz band: eye surgeons holding an
    instrument still showed 49 µm RMS error (C. N. Riviere, R. S. Rader, P. K. Khosla,
    "Characteristics of hand motion of eye surgeons", Proc. IEEE EMBS 1997), and hand tremor
    is reported at 50–200 µm RMS, commonly in 8–12 Hz (MacLachlan et al., 2014).

    Attributes:
        speed: The intended tool speed (m/s).
        angular_speed: The intended angular speed (rad/s).
        tremor_amplitude: RMS tremor displacement per axis (m).
        tremor_angular_amplitude: RMS tremor rotation per axis (rad).
        tremor_band_hz: The tremor band [low, high] (Hz).
        drift_speed: RMS speed of the slow random drift of the hand (m/s).
        drift_time_constant: Correlation time of the drift (s).
        aim_error: RMS of the constant error in the intended direction (rad); the surgeon
            aims this far off, differently in each trial.
        wobble: Amplitude of the lateral wobble as a fraction of ``speed``.
        wobble_hz: Frequency of the lateral wobble (Hz).
    """

    speed: float = 0.005
    angular_speed: float = 0.5
    tremor_amplitude: float = 50e-6
    tremor_angular_amplitude: float = 1e-3
    tremor_band_hz: list[float] = field(default_factory=lambda: [8.0, 12.0])
    drift_speed: float = 2e-4
    drift_time_constant: float = 2.0
    aim_error: float = 0.05
    wobble: float = 0.3
    wobble_hz: float = 0.5

    def check(self, fail) -> None:
        """Calls ``fail(field, message)`` on the first bad value."""
        positive(fail, "surgeon.speed", self.speed, upper=0.1)
        positive(fail, "surgeon.angular_speed", self.angular_speed, upper=2.0)
        positive(fail, "surgeon.drift_time_constant", self.drift_time_constant)
        positive(fail, "surgeon.wobble_hz", self.wobble_hz)
        for name in (
            "tremor_amplitude",
            "tremor_angular_amplitude",
            "drift_speed",
            "aim_error",
            "wobble",
        ):
            non_negative(fail, f"surgeon.{name}", getattr(self, name))
        band = self.tremor_band_hz
        if len(band) != 2 or not 0 < band[0] < band[1] <= 100:
            fail("surgeon.tremor_band_hz", f"must be [low, high] with 0 < low < high; got {band}")
