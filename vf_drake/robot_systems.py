"""Small systems around the robot: the kinematic robot, servo feedforward, encoder noise."""

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.multibody.tree import JointIndex
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import Adder, MatrixGain, RandomSource


class KinematicRobot(LeafSystem):
    """A robot that follows its joint command exactly: state out = command in.

    .. pydrake_system::

        name: KinematicRobot
        input_ports:
        - joint_state_command
        output_ports:
        - state

    ``state`` is [q; v] (rad, m; rad/s, m/s), size 2n, equal to ``joint_state_command`` with
    direct feedthrough. Connect it to a controller whose outputs come from its state (as
    :class:`~vf_drake.controller.VirtualFixtureController`'s do), and set the controller's
    initial command to q0.
    """

    def __init__(self, num_positions: int):
        super().__init__()
        size = 2 * num_positions
        self._command = self.DeclareVectorInputPort("joint_state_command", size)
        self.DeclareVectorOutputPort("state", size, self._CalcState)

    def _CalcState(self, context, output: BasicVector):
        output.SetFromVector(self._command.Eval(context))


class ServoFeedforward(LeafSystem):
    """The servo's feedforward: cancel gravity and the joints' viscous damping.

    u = B⁺ (−τ_g(q) + D v_d), with D the joints' damping coefficients and v_d the desired joint
    velocities — what a robot's drive adds to its PD loop so that it tracks a moving set-point
    without a steady lag.

    .. pydrake_system::

        name: ServoFeedforward
        input_ports:
        - state
        - desired_state
        output_ports:
        - actuation

    Args:
        plant: The simulated, finalized plant (its context is owned here for the calc).
        gravity: Cancel gravity.
        damping: Cancel the joints' damping at the desired velocity.
    """

    def __init__(self, plant, *, gravity: bool = True, damping: bool = True):
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._B_pinv = plant.MakeActuationMatrixPseudoinverse().toarray()
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._nq = nq
        self._gravity = gravity
        self._D = np.zeros(nv)
        if damping:
            for i in range(plant.num_joints()):
                joint = plant.get_joint(JointIndex(i))
                if joint.num_velocities():
                    start = joint.velocity_start()
                    self._D[start : start + joint.num_velocities()] = (
                        joint.default_damping_vector()
                    )
        self._state = self.DeclareVectorInputPort("state", nq + nv)
        self._desired = self.DeclareVectorInputPort("desired_state", nq + nv)
        self.DeclareVectorOutputPort("actuation", plant.num_actuators(), self._CalcActuation)

    def _CalcActuation(self, context, output: BasicVector):
        tau = self._D * self._desired.Eval(context)[self._nq :]
        if self._gravity:
            q = self._state.Eval(context)[: self._nq]
            self._plant.SetPositions(self._plant_context, q)
            tau = tau - self._plant.CalcGravityGeneralizedForces(self._plant_context)
        output.SetFromVector(self._B_pinv @ tau)


def AddEncoderNoise(builder, state_port, num_positions: int, std: float, period: float):
    """Adds Gaussian noise of ``std`` (rad or m) to the positions of a [q; v] port.

    The noise is resampled every ``period`` seconds. Returns the noisy output port.
    """
    n = num_positions
    source = builder.AddNamedSystem(
        "encoder_noise", RandomSource(RandomDistribution.kGaussian, n, period)
    )
    gain = builder.AddNamedSystem(
        "encoder_noise_gain", MatrixGain(np.vstack((std * np.eye(n), np.zeros((n, n)))))
    )
    adder = builder.AddNamedSystem("measured_state", Adder(2, 2 * n))
    builder.Connect(source.get_output_port(0), gain.get_input_port())
    builder.Connect(gain.get_output_port(), adder.get_input_port(0))
    builder.Connect(state_port, adder.get_input_port(1))
    return adder.get_output_port(), source
