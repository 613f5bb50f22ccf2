"""SimulatedSurgeon: a seeded hand that tries to do the task, with tremor, drift and aim error."""

import math

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from vf_drake.geometry import cross3, norm3
from vf_drake.kinematics import TaskFrameEvaluator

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
        self._amplitude = rms * math.sqrt(2.0 / _COMPONENTS)

    def value(self, t: float) -> np.ndarray:
        """x(t), shape (axes,)."""
        return self._amplitude * np.sin(self._omega * t + self._phase).sum(axis=1)

    def rate(self, t: float) -> np.ndarray:
        """ẋ(t), shape (axes,)."""
        return self._amplitude * (self._omega * np.cos(self._omega * t + self._phase)).sum(axis=1)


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

    Args:
        task: The :class:`~vf_drake.tasks.base.Task` (gives ``intent`` and its frames).
        plant: The controller's plant (for the kinematics the intent needs).
        config: A :class:`~vf_drake.inputs.config.SurgeonConfig`.
        seed: The trial's random seed.
    """

    def __init__(self, task, plant, config, *, seed: int):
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
        self._tremor = BandNoise(config.tremor_amplitude, config.tremor_band_hz, 3, rng)
        self._tremor_angular = BandNoise(
            config.tremor_angular_amplitude, config.tremor_band_hz, 3, rng
        )
        drift_band = (0.2 / config.drift_time_constant, 1.0 / config.drift_time_constant)
        self._drift = BandNoise(config.drift_speed, drift_band, 3, rng)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        aim = rng.normal() * config.aim_error
        self._R_aim = RotationMatrix(AngleAxis(aim, axis)).matrix()
        self._wobble_phase = rng.uniform(0.0, 2.0 * math.pi)

        self._state_port = self.DeclareVectorInputPort("robot_state", 2 * n)
        self._phase_port = self.DeclareVectorInputPort("phase", 1)
        self.DeclareVectorOutputPort("twist", 6, self._CalcTwist)
        self.DeclareVectorOutputPort("intent", 6, self._CalcIntent)
        self.DeclareVectorOutputPort("tremor", 6, self._CalcTremor)

    def _phase(self, context) -> int:
        if not self._phase_port.HasValue(context):
            return 0
        value = self._phase_port.Eval(context)[0]
        return round(value) if math.isfinite(value) else 0

    def _kinematics(self, context) -> dict:
        q = self._state_port.Eval(context)[: self._n]
        self._plant.SetPositions(self._plant_context, q)
        return {name: ev.Calc(self._plant_context) for name, ev in self._frames.items()}

    def _intent(self, context, kinematics) -> np.ndarray:
        return np.asarray(
            self._task.intent(context.get_time(), kinematics, self._phase(context)), dtype=float
        )

    def _CalcIntent(self, context, output: BasicVector):
        output.SetFromVector(self._intent(context, self._kinematics(context)))

    def _CalcTwist(self, context, output: BasicVector):
        t = context.get_time()
        kinematics = self._kinematics(context)
        intent = self._intent(context, kinematics)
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
        v = v + self._drift.value(t) + self._tremor.rate(t)
        omega = omega + self._tremor_angular.rate(t)
        output.SetFromVector(np.r_[omega, v])

    def _CalcTremor(self, context, output: BasicVector):
        t = context.get_time()
        output.SetFromVector(np.r_[self._tremor_angular.value(t), self._tremor.value(t)])
