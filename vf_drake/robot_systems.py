"""Small systems around the robot: the kinematic robot, servo feedforward, encoder noise."""

import logging

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.multibody.tree import JointIndex
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain, PassThrough, RandomSource

_log = logging.getLogger("vf_drake")


class KinematicRobot(Diagram):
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

    A Diagram of Drake's ``PassThrough``, so no Python runs for it in the loop (the Python
    LeafSystem it replaces cost ~3 µs an evaluation, twice a tick).
    """

    def __init__(self, num_positions: int):
        super().__init__()
        builder = DiagramBuilder()
        through = builder.AddNamedSystem("pass_through", PassThrough(2 * num_positions))
        builder.ExportInput(through.get_input_port(), "joint_state_command")
        builder.ExportOutput(through.get_output_port(), "state")
        builder.BuildInto(self)


def AddServoFeedforward(
    builder, plant, state_port, desired_state_port, *, gravity: bool = True, damping: bool = True
):
    """Adds the servo's feedforward: cancel gravity and the joints' viscous damping.

    u = B⁺ (−τ_g(q) + D v_d), with D the joints' damping coefficients and v_d the desired joint
    velocities — what a robot's drive adds to its PD loop so that it tracks a moving set-point
    without a steady lag. Built of Drake's own systems (``InverseDynamics`` in gravity
    compensation mode, ``MatrixGain``, ``Adder``), so no Python runs in the simulation loop for
    it: the Python system it replaces cost ~85 µs a step, as much as the plant's own step.

    Args:
        builder: The DiagramBuilder.
        plant: The simulated, finalized plant.
        state_port: The plant's [q; v] output (for gravity).
        desired_state_port: The servo set-point [q_d; v_d] (rad, m; rad/s, m/s), size 2n.
        gravity: Cancel gravity.
        damping: Cancel the joints' damping at the desired velocity.

    Returns:
        The actuation output port (N·m or N per actuator), to connect to the plant's
        actuation input.
    """
    nq, nv = plant.num_positions(), plant.num_velocities()
    B_pinv = plant.MakeActuationMatrixPseudoinverse().toarray()
    D = np.zeros(nv)
    if damping:
        for i in range(plant.num_joints()):
            joint = plant.get_joint(JointIndex(i))
            if joint.num_velocities():
                start = joint.velocity_start()
                D[start : start + joint.num_velocities()] = joint.default_damping_vector()
    # B⁺ D v_d, read off the desired state [q_d; v_d].
    damping_gain = np.hstack((np.zeros((B_pinv.shape[0], nq)), B_pinv * D))
    damped = builder.AddNamedSystem("servo_feedforward.damping", MatrixGain(damping_gain))
    builder.Connect(desired_state_port, damped.get_input_port())
    if not gravity:
        return damped.get_output_port()
    # −τ_g(q): InverseDynamics' gravity compensation.
    compensation = builder.AddNamedSystem(
        "servo_feedforward.gravity",
        InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation),
    )
    builder.Connect(state_port, compensation.get_input_port_estimated_state())
    to_actuators = builder.AddNamedSystem("servo_feedforward.gravity_gain", MatrixGain(B_pinv))
    builder.Connect(
        compensation.get_output_port_generalized_force(), to_actuators.get_input_port()
    )
    total = builder.AddNamedSystem("servo_feedforward", Adder(2, B_pinv.shape[0]))
    builder.Connect(damped.get_output_port(), total.get_input_port(0))
    builder.Connect(to_actuators.get_output_port(), total.get_input_port(1))
    return total.get_output_port()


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


#: A servo joint less damped than this rings: a step response overshoots by 37 % at 0.3.
MIN_DAMPING_RATIO = 0.3


def WarnIfServoRings(plant, q0, gains) -> list[str]:
    """Logs a warning for each joint type (prismatic, revolute) whose PD servo ``gains`` leave
    one-degree-of-freedom joints underdamped at q0: ζ = (k_d + b) / (2 √(k_p m)) <
    :data:`MIN_DAMPING_RATIO`, with m the joint's diagonal of the mass matrix at q0 (kg or
    kg·m²; the rotor's reflected inertia is in it) and b its viscous damping (the feedforward
    cancels b v_d, so b damps v − v_d too). The warning names those joints and the k_d that
    damps them all.

    A ringing servo overshoots what the controller commanded, and so its fixtures: with
    ``revolute_kd: 1e-3`` a trocar's port had gone 0.34 mm beyond its 0.1 mm, every tick OK.

    Args:
        plant: A finalized MultibodyPlant of the robot (the controller's model will do).
        q0: The joint positions to take the inertia at (rad or m), shape (n,).
        gains: The :class:`~vf_drake.scenario.PdGains`.

    Returns:
        The warnings logged (for a caller to show or test).
    """
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q0)
    M = plant.CalcMassMatrix(context)
    rings = {}  # joint type → [(ζ, joint name, the k_d that gives MIN_DAMPING_RATIO)]
    for i in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(i))
        if joint.num_velocities() != 1:
            continue
        kind = "prismatic" if joint.type_name() == "prismatic" else "revolute"
        kp, kd = getattr(gains, f"{kind}_kp"), getattr(gains, f"{kind}_kd")
        m = float(M[joint.velocity_start(), joint.velocity_start()])
        b = float(joint.default_damping_vector()[0])
        zeta = (kd + b) / (2.0 * np.sqrt(kp * m))
        if zeta < MIN_DAMPING_RATIO:
            least = 2.0 * MIN_DAMPING_RATIO * np.sqrt(kp * m) - b
            rings.setdefault(kind, []).append((zeta, joint.name(), least))
    said = []
    for kind, joints in rings.items():
        zeta, name, _ = min(joints)
        names = ", ".join(f"'{j[1]}'" for j in joints)
        said.append(
            f"plant.pd: {kind}_kd {getattr(gains, f'{kind}_kd'):g} with {kind}_kp "
            f"{getattr(gains, f'{kind}_kp'):g} leaves the servo underdamped on {names} "
            f"(damping ratio down to {zeta:.2g}, on '{name}'): it rings and overshoots the "
            f"commands, and with them the fixtures; {kind}_kd ≥ "
            f"{max(j[2] for j in joints):.3g} gives each ζ ≥ {MIN_DAMPING_RATIO:g}"
        )
        _log.warning("%s", said[-1])
    return said


def WarnIfNoiseDrifts(problem, q0, std: float, period: float) -> list[str]:
    """Logs a warning for each fixture that encoder noise of ``std`` would walk out of its
    tolerance when each step starts from the noisy reading (``step_from: measured``).

    The reading's noise then enters every command, and a fixture corrects at most
    ``correction_speed`` × h a tick: a random walk held back by that drift settles about
    σ² / (2 correction_speed h) outside, σ the frame's noise per tick (std × the frame's
    Jacobian's Frobenius norm at q0, rad or m). A trocar's port had drifted 2.3 mm out of its
    0.1 mm on a stiff robot with 1e-4 rad noise.

    Returns:
        The warnings logged (for a caller to show or test).
    """
    said = []
    for fixture in problem.fixtures:
        correction = fixture.correction_speed * period
        if fixture.tolerance <= 0 or correction <= 0 or fixture.recovery != "approach":
            continue
        try:
            J = problem.FrameKinematics(q0, fixture.frame.name).J_WF
        except KeyError:  # a frame the problem does not evaluate (a keep-clear pair's)
            continue
        rows = J[:3] if fixture.acts_on == "rotation" else J[3:]
        sigma = std * float(np.linalg.norm(rows))
        drift = sigma**2 / (2.0 * correction)
        if drift <= fixture.tolerance:
            continue
        scale, unit = fixture.error_unit
        said.append(
            f"noise.encoder: {std:g} on the readings moves fixture '{fixture.name}''s frame "
            f"about {sigma * scale:.3g} {unit} a tick, and each step starts from the reading "
            f"(plant.step_from: measured), so that noise enters every command; correcting at "
            f"most {correction * scale:.3g} {unit} a tick, the fixture can drift of the order "
            f"of {drift * scale:.3g} {unit} outside its {fixture.tolerance * scale:.3g} {unit} "
            "tolerance (plant.step_from: command steps from the command instead)"
        )
        _log.warning("%s", said[-1])
    return said
