"""SimulatedSurgeon: a seeded hand that tries to do the task, with tremor, drift and aim error."""

import math

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from vf_drake.errors import ScenarioError
from vf_drake.geometry import cross3, norm3
from vf_drake.inputs.frames import FramePlacement
from vf_drake.kinematics import SetFinitePositions, TaskFrameEvaluator

#: Sinusoids summed per axis for the tremor and the drift (band-limited noise, stateless).
_COMPONENTS = 16


class BandNoise:
    """Band-limited noise as a sum of sinusoids with random frequencies and phases.

    x(t) = Σ_k a sin(2π f_k t + φ_k), f_k uniform in the band, a = rms·√(2/K), so the RMS of
    x is ``rms`` per axis. Stateless: any time can be evaluated, in any order.

    Args:
        rms: RMS amplitude per axis.
        band_hz: (low, high) frequencies (Hz).
        axes: Number of independent axes.
        rng: A ``numpy.random.Generator``.
    """

    def __init__(self, rms: float, band_hz, axes: int, rng):
        low, high = band_hz
        self._omega = 2.0 * math.pi * rng.uniform(low, high, (axes, _COMPONENTS))
        self._phase = rng.uniform(0.0, 2.0 * math.pi, (axes, _COMPONENTS))
        self._amplitude = np.full(axes, rms * math.sqrt(2.0 / _COMPONENTS))

    @classmethod
    def Stack(cls, noises) -> "BandNoise":
        """One noise whose axes are those of ``noises`` in order (one sine and one cosine
        evaluation a sample instead of one per noise and quantity)."""
        stacked = cls.__new__(cls)
        stacked._omega = np.vstack([n._omega for n in noises])
        stacked._phase = np.vstack([n._phase for n in noises])
        stacked._amplitude = np.concatenate([n._amplitude for n in noises])
        return stacked

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x(t), ẋ(t)), each shape (axes,)."""
        angle = self._omega * t + self._phase
        value = self._amplitude * np.sin(angle).sum(axis=1)
        return value, self._amplitude * (self._omega * np.cos(angle)).sum(axis=1)


class SimulatedSurgeon(LeafSystem):
    """The surgeon's hand: the task's intent plus physiological tremor, drift and aim error.

    .. pydrake_system::

        name: SimulatedSurgeon
        input_ports:
        - robot_state
        - phase (optional)
        output_ports:
        - twist
        - intent
        - tremor
        - tremor_rate

    Input ports:
        robot_state: True [q; v] of the robot (the hand feels the real tool), size 2n.
        phase: The active phase of a multi-step task, size 1; unconnected means 0.

    Output ports:
        twist: What the hand does, [ω; v] of the task's command frame in world (rad/s, m/s):
            intent, turned by the trial's aim error, plus lateral wobble, slow drift and
            tremor. Size 6.
        intent: The task's intent alone (what the surgeon means to do), size 6.
        tremor: The tremor displacement now, [rotation (rad); translation (m)], size 6 —
            the reference for the tremor-attenuation figure.
        tremor_rate: The tremor's velocity alone, [ω; v] (rad/s, m/s), size 6 — the part of
            ``twist`` that is the hand's physiological motion rather than its command: a
            motion-scaled master sees it unscaled, a joystick as a displacement of the stick.

    What the task's intent tracks from sample to sample (a path's closest point) lives in the
    task, not in the Context: the initialization event resets it (:meth:`Task.Reset
    <vf_drake.tasks.base.Task.Reset>`), so that a Diagram simulated again, or a context
    re-initialized, starts afresh. Two contexts simulated in alternation would share it.

    Args:
        task: The :class:`~vf_drake.tasks.base.Task` (gives ``intent`` and its frames).
        plant: The controller's plant (for the kinematics the intent needs).
        config: A :class:`~vf_drake.inputs.config.SurgeonConfig`.
        seed: The trial's random seed.
        sample_period: How often the hand is sampled (s); 1 ms by default.
    """

    def __init__(self, task, plant, config, *, seed: int, sample_period: float = 1e-3):
        super().__init__()
        self._task = task
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._frames = {f.name: TaskFrameEvaluator(plant, f) for f in task.intent_frames()}
        self._command = task.command_frame().name
        if self._command not in self._frames:
            self._frames[self._command] = TaskFrameEvaluator(plant, task.command_frame())
        n = plant.num_positions()
        self._n = n
        self.config = config
        rng = np.random.default_rng(seed)
        tremor = BandNoise(config.tremor_amplitude, config.tremor_band_hz, 3, rng)
        tremor_angular = BandNoise(config.tremor_angular_amplitude, config.tremor_band_hz, 3, rng)
        drift_band = (0.2 / config.drift_time_constant, 1.0 / config.drift_time_constant)
        drift = BandNoise(config.drift_speed, drift_band, 3, rng)
        # Axes [tremor rotation (rad); tremor translation (m); drift velocity (m/s)].
        self._noise = BandNoise.Stack([tremor_angular, tremor, drift])
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        aim = rng.normal() * config.aim_error
        self._R_aim = RotationMatrix(AngleAxis(aim, axis)).matrix()
        self._wobble_phase = rng.uniform(0.0, 2.0 * math.pi)

        self._state_port = self.DeclareVectorInputPort("robot_state", 2 * n)
        self._phase_port = self.DeclareVectorInputPort("phase", 1)
        # The hand is sampled at 1 kHz whatever the control period, so that a sensor's filter
        # sees the tremor (8–12 Hz) without aliasing; every output is one sample.
        # One state group per output, so that each output is the state itself (no Python).
        self._twist, self._intent, self._tremor_now, self._tremor_rate = (
            self.DeclareDiscreteState(6) for _ in range(4)
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._Initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period, 0.0, self._Sample)
        self.DeclareStateOutputPort("twist", self._twist)
        self.DeclareStateOutputPort("intent", self._intent)
        self.DeclareStateOutputPort("tremor", self._tremor_now)
        self.DeclareStateOutputPort("tremor_rate", self._tremor_rate)

    def _phase(self, context) -> int:
        if not self._phase_port.HasValue(context):
            return 0
        value = self._phase_port.Eval(context)[0]
        return round(value) if math.isfinite(value) else 0

    def _Initialize(self, context, discrete_state):
        # A new run (a new Simulator, or a context re-initialized) starts the task's intent
        # afresh: a path's closest point, tracked to where the last run ended, would start there.
        self._task.Reset()
        self._Sample(context, discrete_state)

    def _Sample(self, context, discrete_state):
        t = context.get_time()
        q = self._state_port.Eval(context)[: self._n]
        if not SetFinitePositions(self._plant, self._plant_context, q):
            return  # a state not finite (a user's measured one): the last sample stands
        kinematics = {name: ev.CalcPose(self._plant_context) for name, ev in self._frames.items()}
        intent = np.asarray(self._task.intent(t, kinematics, self._phase(context)), dtype=float)
        c = self.config
        omega = self._R_aim @ intent[:3]
        v = self._R_aim @ intent[3:]
        speed = norm3(v)
        if speed > 1e-12 and c.wobble > 0:
            # Wobble across the intended motion, in the plane ⊥ the tool axis.
            lateral = cross3(v, kinematics[self._command].axis_W)
            length = norm3(lateral)
            if length > 1e-12:
                phase = 2.0 * math.pi * c.wobble_hz * t + self._wobble_phase
                v = v + lateral * (c.wobble * speed * math.sin(phase) / length)
        noise, noise_rate = self._noise.sample(t)
        twist = discrete_state.get_mutable_value(self._twist)
        twist[:3] = omega + noise_rate[:3]
        twist[3:] = v + noise[6:] + noise_rate[3:6]
        discrete_state.get_mutable_value(self._intent)[:] = intent
        discrete_state.get_mutable_value(self._tremor_now)[:] = noise[:6]
        discrete_state.get_mutable_value(self._tremor_rate)[:] = noise_rate[:6]


class HandOnHandle(LeafSystem):
    """The surgeon's hand on the instrumented handle: the wrench that makes the tool move.

    In cooperative ("steady hand") control the tool moves at the admittance times the handle
    wrench. The hand pushes with the inverse of that map: for the hand's twist V_C = [ω; v] of
    the command frame C, the handle S must move at ω and v_S = v − ω × p_SC (p_SC from the
    sensor origin to C, world), so the hand applies τ = ω / k_ω and f = v_S / k_v at S.

    .. pydrake_system::

        name: HandOnHandle
        input_ports:
        - twist
        - robot_state
        output_ports:
        - wrench

    Input ports:
        twist: The hand's twist of the command frame, [ω; v] in world (rad/s, m/s), size 6 —
            the surgeon's ``twist`` output.
        robot_state: True [q; v] of the robot, size 2n.

    Output ports:
        wrench: The wrench the hand applies at the sensor origin, [τ; f] in world axes
            (N·m, N), size 6 — Drake's SpatialForce order, rotation first.

    Args:
        plant: The controller's plant.
        command_frame: The task's command frame (a TaskFrame).
        sensor_frame: The TaskFrame of the F/T sensor.
        admittance_linear: k_v ((m/s)/N), > 0.
        admittance_angular: k_ω ((rad/s)/(N·m)), > 0.
    """

    def __init__(self, plant, command_frame, sensor_frame, admittance_linear, admittance_angular):
        super().__init__()
        if not (admittance_linear > 0 and admittance_angular > 0):
            raise ScenarioError(
                "field 'input.force': the admittance gains must be > 0; got "
                f"{admittance_linear!r} and {admittance_angular!r}"
            )
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._command = FramePlacement(plant, command_frame)
        self._sensor = FramePlacement(plant, sensor_frame)
        self._k_v = float(admittance_linear)
        self._k_w = float(admittance_angular)
        self._n = plant.num_positions()
        self._twist = self.DeclareVectorInputPort("twist", 6)
        self._state = self.DeclareVectorInputPort("robot_state", 2 * self._n)
        self.DeclareVectorOutputPort("wrench", 6, self._CalcWrench)

    def _CalcWrench(self, context, output: BasicVector):
        V = self._twist.Eval(context)
        if not SetFinitePositions(
            self._plant, self._plant_context, self._state.Eval(context)[: self._n]
        ):
            output.SetFromVector(np.zeros(6))  # a state not finite: the hand lets go
            return
        p_WC = self._command.X_WF(self._plant_context).translation()
        p_WS = self._sensor.X_WF(self._plant_context).translation()
        omega = V[:3]
        v_S = V[3:] - cross3(omega, p_WC - p_WS)
        output.SetFromVector(np.r_[omega / self._k_w, v_S / self._k_v])


class HandOnJoystick(LeafSystem):
    """The surgeon's hand on a rate joystick: the stick deflection that asks for the twist.

    The hand holds the stick where the joystick commands its deliberate twist (the twist
    without tremor, over the full-scale speeds, pushed past the dead zone as a practised user
    does); the tremor moves the stick by the hand's tremor displacement over the stick's
    travel, so a rate joystick integrates it away.

    .. pydrake_system::

        name: HandOnJoystick
        input_ports:
        - twist
        - tremor_rate
        - tremor
        output_ports:
        - deflection

    Input ports:
        twist, tremor_rate, tremor: The surgeon's outputs of the same names (size 6 each).

    Output ports:
        deflection: Stick deflections [ωx, ωy, ωz, vx, vy, vz], size 6 (unclipped; the
            joystick clips to [−1, 1]).

    Args:
        max_speed, max_angular_speed: The joystick's full-scale speeds (m/s, rad/s).
        dead_zone: The joystick's dead zone (fraction of full scale).
        travel, angle_travel: Hand displacement (m) and rotation (rad) at full deflection.
    """

    def __init__(self, max_speed, max_angular_speed, dead_zone, travel, angle_travel):
        super().__init__()
        self._rate_scale = 1.0 / np.r_[[max_angular_speed] * 3, [max_speed] * 3]
        self._dead_zone = float(dead_zone)
        self._displacement_scale = 1.0 / np.r_[[angle_travel] * 3, [travel] * 3]
        self._twist = self.DeclareVectorInputPort("twist", 6)
        self._tremor_rate = self.DeclareVectorInputPort("tremor_rate", 6)
        self._tremor = self.DeclareVectorInputPort("tremor", 6)
        self.DeclareVectorOutputPort("deflection", 6, self._CalcDeflection)

    def _CalcDeflection(self, context, output: BasicVector):
        wanted = self._rate_scale * (self._twist.Eval(context) - self._tremor_rate.Eval(context))
        # The inverse of the dead zone: the hand pushes past it to get what it wants.
        held = np.sign(wanted) * (self._dead_zone + (1.0 - self._dead_zone) * np.abs(wanted))
        output.SetFromVector(held + self._displacement_scale * self._tremor.Eval(context))


class HandOnMaster(LeafSystem):
    """The surgeon's hand on a motion-scaled master: the master handle's twist.

    To move the slave by its deliberate twist the hand moves the master by that twist over the
    motion scale; the tremor is the hand's own and passes unscaled to the master (the slave
    then sees it scaled down). The result is expressed in the master's base frame B.

    .. pydrake_system::

        name: HandOnMaster
        input_ports:
        - twist
        - tremor_rate
        output_ports:
        - master_twist

    Input ports:
        twist, tremor_rate: The surgeon's outputs of the same names (size 6 each, world).

    Output ports:
        master_twist: The master handle's spatial velocity [ω; v] in B (rad/s, m/s), size 6.

    Args:
        scale, angular_scale: The master's motion scaling (slave per master motion).
        R_WB: The master base's orientation in world (3×3).
    """

    def __init__(self, scale, angular_scale, R_WB):
        super().__init__()
        R_BW = np.asarray(R_WB, dtype=float).T
        self._R_BW = R_BW
        self._inverse_scale = np.r_[[1.0 / angular_scale] * 3, [1.0 / scale] * 3]
        self._twist = self.DeclareVectorInputPort("twist", 6)
        self._tremor_rate = self.DeclareVectorInputPort("tremor_rate", 6)
        self.DeclareVectorOutputPort("master_twist", 6, self._CalcMasterTwist)

    def _CalcMasterTwist(self, context, output: BasicVector):
        tremor = self._tremor_rate.Eval(context)
        V_W = self._inverse_scale * (self._twist.Eval(context) - tremor) + tremor
        output.SetFromVector(np.r_[self._R_BW @ V_W[:3], self._R_BW @ V_W[3:]])
