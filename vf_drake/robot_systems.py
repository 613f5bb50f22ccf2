"""Small systems around the robot: the kinematic robot, servo feedforward, encoder noise."""

import logging
import math

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.multibody.tree import JointIndex
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain, PassThrough, RandomSource

from vf_drake.errors import FixtureError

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
    the robot's one-degree-of-freedom joints of that type underdamped at q0.

    The damping ratio is the modes': ζ = −Re λ / |λ| of the eigenvalues λ of
    M q̈ + (k_d + B) q̇ + k_p q = 0, with M those joints' block of the mass matrix at q0 (the
    rotors' reflected inertia is in it) and B their viscous damping (the feedforward cancels
    B v_d, so B damps v − v_d too): an arm's joints share their inertia, and its least damped
    mode is less damped than any one joint alone would be. A mode below
    :data:`MIN_DAMPING_RATIO` is warned of, with the joints it moves most and the least k_d
    (rounded up) that damps every mode.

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
    joints = {}  # joint type → [(velocity index, joint name, its viscous damping)]
    servo = {}  # joint type → (k_p, k_d)
    for i in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(i))
        if joint.num_velocities() == 1:
            kind, kp, kd = gains.of(joint)
            servo[kind] = kp, kd
            entry = (
                joint.velocity_start(),
                joint.name(),
                float(joint.default_damping_vector()[0]),
            )
            joints.setdefault(kind, []).append(entry)
    said = []
    for kind, entries in joints.items():
        index = [e[0] for e in entries]
        block, b = M[np.ix_(index, index)], np.array([e[2] for e in entries])
        kp, kd = servo[kind]
        zeta, ringing = _ModeDamping(block, kp, kd + b)
        if zeta >= MIN_DAMPING_RATIO:
            continue
        least = _RoundedUp(_LeastDamping(block, kp, kd, b))
        names = ", ".join(f"'{entries[k][1]}'" for k in ringing)
        said.append(
            f"plant.pd: {kind}_kd {kd:g} with {kind}_kp {kp:g} leaves the servo underdamped: "
            f"its least damped mode has a damping ratio of {zeta:.2g}, and the modes below "
            f"{MIN_DAMPING_RATIO:g} move {names} most; it rings and overshoots the commands, "
            f"and with them the fixtures; {kind}_kd ≥ {least:g} gives every mode "
            f"ζ ≥ {MIN_DAMPING_RATIO:g}"
        )
        _log.warning("%s", said[-1])
    return said


def _ModeDamping(M, kp: float, damping) -> tuple[float, list[int]]:
    """(the least damping ratio of M q̈ + diag(damping) q̇ + kp q = 0, the joints — indices into
    M — that the modes below :data:`MIN_DAMPING_RATIO` move most, in order); (inf, []) for a
    model whose modes cannot be computed (a singular or absurd mass matrix: its run says so)."""
    n = len(M)
    with np.errstate(all="ignore"):
        try:
            M_inv = np.linalg.inv(M)
            A = np.block([[np.zeros((n, n)), np.eye(n)], [-kp * M_inv, -M_inv * damping]])
            eigenvalues, vectors = np.linalg.eig(A)
        except np.linalg.LinAlgError:
            return math.inf, []
        zeta = -eigenvalues.real / np.abs(eigenvalues)
    if not np.all(np.isfinite(zeta)):
        return math.inf, []
    ringing = np.flatnonzero(zeta < MIN_DAMPING_RATIO)
    return float(zeta.min()), sorted({int(np.argmax(np.abs(vectors[:n, k]))) for k in ringing})


def _LeastDamping(M, kp: float, kd: float, b) -> float:
    """The least k_d ≥ ``kd`` that puts every mode at :data:`MIN_DAMPING_RATIO` or above
    (bisection: more k_d damps every mode more)."""
    lo, hi = kd, max(kd, 1e-12) * 2.0
    for _ in range(400):  # doublings: from 1e-12 past any real gain
        if _ModeDamping(M, kp, hi + b)[0] >= MIN_DAMPING_RATIO:
            break
        lo, hi = hi, hi * 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _ModeDamping(M, kp, mid + b)[0] < MIN_DAMPING_RATIO else (lo, mid)
    return hi


def _RoundedUp(value: float, digits: int = 3) -> float:
    """``value`` > 0 rounded up to ``digits`` significant digits."""
    step = 10.0 ** (math.floor(math.log10(value)) - digits + 1)
    return math.ceil(value / step) * step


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
        except FixtureError:  # a frame the problem does not evaluate (a keep-clear pair's)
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
