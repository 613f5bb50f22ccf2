"""One place that wires the chosen input source between the surgeon and the controller.

Every source ends in the same contract: ``user_input`` — the desired spatial velocity of the
task's command frame, [ω; v] in world (rad/s, m/s) — and ``user_input_valid`` (1 = valid; the
controller holds while it is 0). The simulated surgeon drives each device the way a hand would:

=========  ================================================================================
source     what the surgeon's hand does (systems added, by name)
=========  ================================================================================
script     its twist is the input, always valid: an ideal device (``input``)
force      pushes on the instrumented handle (``surgeon_hand`` → F/T ``input``), or a
           real F/T sensor publishes its readings on LCM (``force_lcm``, ``source: lcm``;
           the ``DrakeLcm`` is the ``input`` system's ``lcm`` attribute)
joystick   holds the stick (``surgeon_hand`` → ``input``), or a person moves the gamepad
           in Meshcat (``driven_by: gamepad``); the joystick also drives ``relax``
           (its button, or the gamepad's)
master     moves a motion-scaled master (``surgeon_hand`` → ``master_device`` → ``input``),
           or a real master publishes its pose on LCM (``master_lcm``, ``source: lcm``;
           the ``DrakeLcm`` to publish on is the ``input`` system's ``lcm`` attribute)
=========  ================================================================================

With Meshcat, a source without a relax action of its own gets a "Relax constraints" button
(``relax_button``, :class:`~vf_drake.inputs.relax_button.RelaxButton`): the way out of a
hold the robot cannot clear by itself.
"""

from typing import NamedTuple

from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.primitives import ConstantVectorSource

from vf_drake.errors import ScenarioError, format_choices
from vf_drake.inputs.config import INPUT_SOURCES
from vf_drake.inputs.force_sensor import ForceSensor
from vf_drake.inputs.force_torque_lcm import AddLcmForceTorque
from vf_drake.inputs.joystick import Joystick
from vf_drake.inputs.master import AddLcmMaster, MasterRobot, SimulatedMasterDevice
from vf_drake.inputs.relax_button import AddRelaxButton
from vf_drake.inputs.surgeon import HandOnHandle, HandOnJoystick, HandOnMaster
from vf_drake.kinematics import TaskFrame
from vf_drake.lcm_bus import OpenLcm


class InputPorts(NamedTuple):
    """An input source's output ports, for the controller's inputs of the same names."""

    user_input: object
    user_input_valid: object
    relax: object = None  # the joystick's relax, or a Meshcat button; None without either
    user_input_fault: object = None  # why the input is invalid (a str); None if not said


def AddInputSource(builder, source, scenario, surgeon, plant, task, robot_state, *, meshcat, seed):
    """Adds the input source; returns its :class:`InputPorts`.

    Args:
        source: ``"script"``, ``"force"``, ``"joystick"`` or ``"master"``.
        scenario: The scenario (its ``input`` settings and control period are used).
        surgeon: The :class:`~vf_drake.inputs.surgeon.SimulatedSurgeon` in the builder.
        plant: The controller's plant (kinematics of the sensor and command frames).
        task: The task (its command frame).
        robot_state: The robot's true [q; v] port.
        meshcat: The Meshcat the joystick reads (and the relax button of the other sources
            goes on), or None.
        seed: The trial's seed (unused: the sensor noise is a Drake RandomSource, seeded by
            the context's random generator).

    Raises:
        ScenarioError: An unknown source, or a joystick driven by a gamepad without Meshcat.
        ModelError: The force sensor's frame is not in the plant.
    """
    del seed  # the noise comes from Drake's RandomSource and the context's seed
    ports = _AddSource(builder, source, scenario, surgeon, plant, task, robot_state, meshcat)
    if ports.relax is None and meshcat is not None:
        ports = ports._replace(relax=AddRelaxButton(builder, meshcat))
    return ports


def _AddSource(builder, source, scenario, surgeon, plant, task, robot_state, meshcat):
    """The source's own systems, as :func:`AddInputSource` describes them."""
    if source not in INPUT_SOURCES:
        raise ScenarioError(
            f"field 'input.source': must be {format_choices(INPUT_SOURCES)}; got {source!r}"
        )
    config = scenario.input
    h = scenario.control_period
    if source == "script":
        # The surgeon's hand motion goes straight to the controller: an ideal input device.
        valid = builder.AddNamedSystem("input", ConstantVectorSource([1.0]))
        return InputPorts(surgeon.GetOutputPort("twist"), valid.get_output_port())

    if source == "force":
        f = config.force
        sensor_frame = TaskFrame("ft_sensor", f.sensor_frame)
        sensor = builder.AddNamedSystem(
            "input", ForceSensor(plant, task.command_frame(), f, period=f.sample_period)
        )
        builder.Connect(robot_state, sensor.GetInputPort("robot_state"))
        if f.source == "lcm":
            # Kept on the system: tests and in-process bridges publish here.
            sensor.lcm = OpenLcm(f.lcm_url, "input.force.lcm_url")
            AddLcmForceTorque(
                builder,
                sensor,
                sensor.lcm,
                channel=f.channel,
                period=f.sample_period,
                timeout=f.timeout,
            )
            return _SaidPorts(sensor)
        hand = builder.AddNamedSystem(
            "surgeon_hand",
            HandOnHandle(
                plant,
                task.command_frame(),
                sensor_frame,
                f.admittance_linear,
                f.admittance_angular,
            ),
        )
        builder.Connect(surgeon.GetOutputPort("twist"), hand.GetInputPort("twist"))
        builder.Connect(robot_state, hand.GetInputPort("robot_state"))
        builder.Connect(hand.GetOutputPort("wrench"), sensor.GetInputPort("wrench"))
        return _SaidPorts(sensor)

    if source == "joystick":
        j = config.joystick
        if j.driven_by == "gamepad" and meshcat is None:
            raise ScenarioError(
                "field 'input.joystick.driven_by': 'gamepad' reads the gamepad in the Meshcat "
                "window; run with --meshcat (or pass a Meshcat), or use 'surgeon'"
            )
        joystick = builder.AddNamedSystem("input", Joystick(j, meshcat))
        if j.driven_by == "surgeon":
            hand = builder.AddNamedSystem(
                "surgeon_hand",
                HandOnJoystick(
                    j.max_speed,
                    j.max_angular_speed,
                    j.dead_zone,
                    j.stick_travel,
                    j.stick_angle_travel,
                ),
            )
            for port in ("twist", "tremor_rate", "tremor"):
                builder.Connect(surgeon.GetOutputPort(port), hand.GetInputPort(port))
            builder.Connect(hand.GetOutputPort("deflection"), joystick.GetInputPort("deflection"))
        return InputPorts(
            joystick.GetOutputPort("user_input"),
            joystick.GetOutputPort("user_input_valid"),
            joystick.GetOutputPort("relax"),
        )

    m = config.master
    master = builder.AddNamedSystem("input", MasterRobot(m, period=h))
    if m.source == "lcm":
        # Kept on the system: tests and in-process bridges publish here.
        master.lcm = OpenLcm(m.lcm_url, "input.master.lcm_url")
        AddLcmMaster(builder, master, master.lcm)
    else:
        R_WB = RotationMatrix(RollPitchYaw(m.world_from_master_rpy)).matrix()
        hand = builder.AddNamedSystem("surgeon_hand", HandOnMaster(m.scale, m.angular_scale, R_WB))
        device = builder.AddNamedSystem("master_device", SimulatedMasterDevice(period=h))
        for port in ("twist", "tremor_rate"):
            builder.Connect(surgeon.GetOutputPort(port), hand.GetInputPort(port))
        builder.Connect(hand.GetOutputPort("master_twist"), device.GetInputPort("master_twist"))
        builder.Connect(device.GetOutputPort("master_pose"), master.GetInputPort("master_pose"))
    return _SaidPorts(master)


def _SaidPorts(source) -> InputPorts:
    """A source's ports, with the ``user_input_fault`` that says why its input is invalid."""
    return InputPorts(
        source.GetOutputPort("user_input"),
        source.GetOutputPort("user_input_valid"),
        user_input_fault=source.GetOutputPort("user_input_fault"),
    )
