"""Scenario settings of the input sources and of the simulated surgeon (SI units)."""

from dataclasses import dataclass, field

from vf_drake.checks import MIN_PERIOD, choice, non_negative, positive, vector
from vf_drake.errors import format_choices
from vf_drake.lcm_bus import lcm_url

#: The values of ``--input`` and of a scenario's ``input.source``.
INPUT_SOURCES = ("script", "force", "joystick", "master")
MASTER_SOURCES = ("simulated", "lcm")
FORCE_SOURCES = ("simulated", "lcm")
JOYSTICK_DRIVERS = ("surgeon", "gamepad")


@dataclass
class ForceSensorConfig:
    """Cooperative ("steady hand") admittance control from the handle's 6-axis F/T sensor.

    The sensor reads the wrench the hand applies at ``sensor_frame``; the admittance maps it to
    the handle's spatial velocity, which is then shifted to the task's command frame. The
    defaults suit an ATI Nano43 (SI-36-0.5) on a tool handle.

    Attributes:
        source: ``"simulated"`` (the simulated surgeon's hand pushes on a simulated sensor) or
            ``"lcm"`` (a real sensor's readings, ``lcmt_force_torque`` in its own axes, from
            LCM: see :mod:`vf_drake.inputs.force_torque_lcm`).
        sensor_frame: The plant frame of the F/T sensor (its origin is where the wrench is
            measured, its axes those of the reading).
        admittance_linear: Desired speed per newton of handle force ((m/s)/N).
        admittance_angular: Desired angular speed per N·m of handle torque ((rad/s)/(N·m)).
        sample_period: How often the sensor is read and the filter runs (s), independent of
            the control period: a 1 kHz sensor keeps the tremor from aliasing below the
            cut-off even when the controller ticks slowly (the paper's 150 ms loop).
        cutoff_hz: Cut-off of the low-pass tremor filter (Hz), below the 8–12 Hz tremor band.
        filter_order: Order of the Butterworth tremor filter (1–4).
        force_noise: Standard deviation of the sensor's force noise (N).
        torque_noise: Standard deviation of the sensor's torque noise (N·m).
        force_bias: Constant force offset of the sensor (N), shape (3,), sensor axes.
        torque_bias: Constant torque offset of the sensor (N·m), shape (3,), sensor axes.
        tare: Zero the sensor at start, with the hand off the handle: the reading of no
            applied wrench (bias plus that sample's noise) is subtracted from every reading.
            A real sensor's tare is the mean of its good readings over ``tare_time``, taken
            again until they stay within ``tare_stillness`` of each other (the input is
            invalid until then): one spike, or a hand moving on the handle, is not tared.
        tare_time: How long a real sensor's readings are averaged for the tare (s).
        tare_stillness: How far (N; N·m × 0.01 m for torques) those readings may spread.
        tare_limit: The largest still mean a real sensor's tare takes, per axis (N; for
            torques, tare_limit × 0.01 m, in N·m): its zero offset, and the handle's weight
            unless ``payload_mass`` takes it off. A larger one is a hand resting on the handle,
            which, tared, would drive the tool back against the hand once it lets go (20 mm/s
            for 5 N at the default admittance); the tare begins again. The default, 5 N
            (0.05 N·m), allows a handle of 0.5 kg whose centre of mass is within 1 cm of the
            sensor's origin; with the handle's mass given, lower it to the sensor's own offset.
        dead_band: Forces below this magnitude (N) command no motion; torques below
            dead_band × 0.01 m likewise.
        force_range: Largest force magnitude per axis the sensor reads (N); beyond it the
            reading is saturated and the input invalid (the robot holds).
        torque_range: Largest torque magnitude per axis the sensor reads (N·m), likewise.
        payload_mass: Mass of what hangs on the sensor's tool side, the handle (kg): its
            weight, which turns with the sensor, is taken off every reading (and added to the
            simulated sensor's), so that a tilted handle does not read as a push.
        payload_com: The payload's centre of mass in the sensor frame (m), shape (3,).
        lcm_url: With ``source: lcm``, the LCM URL; empty for Drake's default (UDP multicast).
        channel: With ``source: lcm``, the channel of the readings.
        timeout: With ``source: lcm``, a reading whose timestamp has not changed for longer
            than this (s) is stale: the input is invalid and the robot holds.
    """

    source: str = "simulated"
    sensor_frame: str = "ft_sensor"
    admittance_linear: float = 0.004
    admittance_angular: float = 5.0
    sample_period: float = 0.001
    cutoff_hz: float = 2.0
    filter_order: int = 2
    force_noise: float = 0.005
    torque_noise: float = 2.0e-5
    force_bias: list[float] = field(default_factory=lambda: [0.02, -0.01, 0.03])
    torque_bias: list[float] = field(default_factory=lambda: [1e-4, 0.0, -1e-4])
    tare: bool = True
    tare_time: float = 0.05
    tare_stillness: float = 0.5
    tare_limit: float = 5.0
    dead_band: float = 0.0
    force_range: float = 36.0
    torque_range: float = 0.5
    payload_mass: float = 0.0
    payload_com: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    lcm_url: str = ""
    channel: str = "VF_FORCE_TORQUE"
    timeout: float = 0.01


@dataclass
class JoystickConfig:
    """A gamepad read from Meshcat (the browser Gamepad API), with sliders as a fallback.

    The sticks command the command frame's velocity in world axes: ``axes`` name the gamepad
    axes for x, y and z; holding ``rotate_button`` makes the same axes command the angular
    velocity about x, y and z instead. In simulation (``driven_by: surgeon``) the surgeon's
    hand drives six simulated axes [ωx, ωy, ωz, vx, vy, vz] directly.

    Attributes:
        driven_by: ``"surgeon"`` (the simulated surgeon moves simulated axes) or ``"gamepad"``
            (a person moves the gamepad in the Meshcat browser window; needs ``--meshcat``).
        max_speed: Tool speed at full deflection (m/s).
        max_angular_speed: Tool angular speed at full deflection (rad/s).
        dead_zone: Deflections below this fraction of full scale command nothing; above it
            the deflection is rescaled so that full scale is still full speed.
        axes: Gamepad axis indices for world x, y and z (standard mapping: 0 = left stick x,
            1 = left stick y, 3 = right stick y).
        axis_signs: Sign of each of ``axes`` (the Gamepad API's stick y is +1 when pulled down).
        rotate_button: Gamepad button held to turn ``axes`` into angular velocity.
        pause_button: Gamepad button that pauses and resumes (toggles the validity flag).
        relax_button: Gamepad button held for the explicit "relax constraints" action.
        poll_period: How often the gamepad is read (s).
        stick_travel: In simulation, the hand displacement at full deflection (m): the
            surgeon's tremor moves the stick by tremor / stick_travel; ≥ 1e-6.
        stick_angle_travel: Likewise for the rotational axes (rad); ≥ 1e-6.
    """

    driven_by: str = "surgeon"
    max_speed: float = 0.01
    max_angular_speed: float = 1.0
    dead_zone: float = 0.08
    axes: list[int] = field(default_factory=lambda: [0, 1, 3])
    axis_signs: list[float] = field(default_factory=lambda: [1.0, -1.0, -1.0])
    rotate_button: int = 4
    pause_button: int = 0
    relax_button: int = 1
    poll_period: float = 0.01
    stick_travel: float = 0.02
    stick_angle_travel: float = 0.35


@dataclass
class MasterConfig:
    """A master device whose pose increments drive the slave tool.

    Attributes:
        source: ``"simulated"`` (a second device in the diagram, driven by the surgeon) or
            ``"lcm"`` (poses from LCM messages, so that a real master can connect).
        scale: Slave motion per unit of master motion (motion scaling, e.g. 0.2 = 5:1); ≥ 1e-6.
        angular_scale: Slave rotation per unit of master rotation; ≥ 1e-6.
        world_from_master_rpy: Roll, pitch, yaw (rad) of the master's base frame in the
            world: master increments are re-expressed by it (e.g. to align with the camera).
        lcm_url: The LCM URL; empty for Drake's default (UDP multicast, what a real master's
            bridge publishes on); ``memq://`` for one process (tests).
        channel: The LCM channel carrying the master pose (``lcmt_drake_signal``, see
            :mod:`vf_drake.inputs.master`).
        timeout: Poses older than this (s) make the input stale.
        clutch: Start with the clutch engaged (motion passes) — false starts disengaged.
    """

    source: str = "simulated"
    scale: float = 0.2
    angular_scale: float = 1.0
    world_from_master_rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    lcm_url: str = ""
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
        choice(fail, "input.force.source", f.source, FORCE_SOURCES)
        if not f.sensor_frame:
            fail("input.force.sensor_frame", "must name the F/T sensor's frame")
        positive(fail, "input.force.sample_period", f.sample_period, least=MIN_PERIOD)
        for name in (
            "admittance_linear",
            "admittance_angular",
            "cutoff_hz",
            "force_range",
            "torque_range",
            "timeout",
            "tare_time",
            "tare_stillness",
            "tare_limit",
        ):
            positive(fail, f"input.force.{name}", getattr(f, name))
        if isinstance(f.filter_order, bool) or f.filter_order not in (1, 2, 3, 4):
            fail("input.force.filter_order", f"must be 1 to 4; got {f.filter_order!r}")
        for name in ("force_noise", "torque_noise", "dead_band", "payload_mass"):
            non_negative(fail, f"input.force.{name}", getattr(f, name))
        for name in ("force_bias", "torque_bias", "payload_com"):
            vector(fail, f"input.force.{name}", getattr(f, name))
        lcm_url(fail, "input.force.lcm_url", f.lcm_url)
        if not f.channel:
            fail("input.force.channel", "must name an LCM channel")
        j = self.joystick
        if j.driven_by not in JOYSTICK_DRIVERS:
            fail(
                "input.joystick.driven_by",
                f"must be {format_choices(JOYSTICK_DRIVERS)}; got {j.driven_by!r}",
            )
        positive(fail, "input.joystick.poll_period", j.poll_period, least=MIN_PERIOD)
        for name in (
            "max_speed",
            "max_angular_speed",
        ):
            positive(fail, f"input.joystick.{name}", getattr(j, name))
        # The hand's motion is divided by them: a subnormal one overflowed to full deflection.
        for name in ("stick_travel", "stick_angle_travel"):
            positive(fail, f"input.joystick.{name}", getattr(j, name), least=1e-6)
        if not 0 <= j.dead_zone < 1:
            fail("input.joystick.dead_zone", f"must be in [0, 1); got {j.dead_zone}")
        if len(j.axes) != 3 or not all(isinstance(a, int) and a >= 0 for a in j.axes):
            fail("input.joystick.axes", f"must be 3 gamepad axis indices ≥ 0; got {j.axes!r}")
        if len(j.axis_signs) != 3 or not all(s in (1, -1) for s in j.axis_signs):
            fail("input.joystick.axis_signs", f"must be 3 values of 1 or -1; got {j.axis_signs!r}")
        buttons = {"rotate_button": j.rotate_button, "pause_button": j.pause_button}
        buttons["relax_button"] = j.relax_button
        for name, value in buttons.items():
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                fail(
                    f"input.joystick.{name}", f"must be a gamepad button index ≥ 0; got {value!r}"
                )
        if len(set(buttons.values())) < 3:
            fail(
                "input.joystick", f"the rotate, pause and relax buttons must differ; got {buttons}"
            )
        m = self.master
        if m.source not in MASTER_SOURCES:
            fail(
                "input.master.source",
                f"must be {format_choices(MASTER_SOURCES)}; got {m.source!r}",
            )
        for name in ("scale", "angular_scale"):  # the hand's motion is divided by them
            positive(fail, f"input.master.{name}", getattr(m, name), least=1e-6)
        positive(fail, "input.master.timeout", m.timeout)
        vector(fail, "input.master.world_from_master_rpy", m.world_from_master_rpy)
        lcm_url(fail, "input.master.lcm_url", m.lcm_url)
        if not m.channel:
            fail("input.master.channel", "must name an LCM channel")


@dataclass
class SurgeonConfig:
    """The simulated surgeon: what the hand does on top of the task's intent.

    The default tremor is 50 µm RMS per axis in the 8–12 Hz band: eye surgeons holding an
    instrument still showed 49 µm RMS error (C. N. Riviere, R. S. Rader, P. K. Khosla,
    "Characteristics of hand motion of eye surgeons", Proc. IEEE EMBS 1997), and hand tremor
    is reported at 50–200 µm RMS, commonly in 8–12 Hz (MacLachlan et al., 2014).

    Attributes:
        speed: The intended tool speed (m/s) where the task leaves it to the surgeon: the
            suturing substeps' (the other tasks' intents set their own: ``push_speed``,
            ``sweep_period``, ``velocity``).
        angular_speed: The intended angular speed (rad/s), likewise (suturing's bite).
        tremor_amplitude: RMS tremor displacement per axis (m).
        tremor_angular_amplitude: RMS tremor rotation per axis (rad).
        tremor_band_hz: The tremor band [low, high] (Hz).
        drift_speed: RMS speed of the slow random drift of the hand (m/s).
        drift_time_constant: Correlation time of the drift (s), ≥ 1 ms.
        aim_error: RMS of the constant error in the intended direction (rad); the surgeon
            aims this far off, differently in each trial.
        wobble: Amplitude of the lateral wobble, a fraction of the intent's speed at each
            instant, across the motion and the tool axis.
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
        # 1/τ sets the drift's band: a subnormal τ overflowed it.
        positive(fail, "surgeon.drift_time_constant", self.drift_time_constant, least=1e-3)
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
