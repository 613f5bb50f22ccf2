"""MakeDiagram: from a scenario to the whole Diagram — robot, input, controller, loggers, view.

::

    SimulatedSurgeon ─ twist/wrench ─▶ input source ─ user_input, valid ─▶ VirtualFixtureController
          ▲                                                                  │ joint_state_command
          │ robot_state                      Sequencer ◀─ goal_errors ───────┤     ▼
          └──────────────── robot (kinematic pass-through, or MultibodyPlant + PD servo)
                                   │ state (+ encoder noise) ──▶ controller, loggers
                                   └─▶ SceneGraph ─▶ MeshcatVisualizer, FixtureVisualizer

Every system is named (``controller``, ``surgeon``, ``input``, ``robot``, ``plant``,
``sequencer``, ``log``), so ``diagram.GetSubsystemByName(...)`` finds it.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
    SceneGraph,
)
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
)
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from vf_drake.clearance.config import AddToPhases, BuildKeepClear
from vf_drake.controller import VirtualFixtureController
from vf_drake.errors import FixtureError, ScenarioError
from vf_drake.fixtures import JointLimits
from vf_drake.fixtures.joint_limits import CheckRateLimit
from vf_drake.inputs.sources import AddInputSource
from vf_drake.inputs.surgeon import SimulatedSurgeon
from vf_drake.kinematics import TaskFrame, joint_names, joint_position_index
from vf_drake.robot_systems import AddEncoderNoise, AddServoFeedforward, KinematicRobot
from vf_drake.scene import AddScene, InitialPositions
from vf_drake.sequencer import Sequencer
from vf_drake.tasks import MakeTask, TaskContext


@dataclass
class ControlModel:
    """The controller's model of the world: a continuous plant of the whole scene at q0.

    Attributes:
        plant: Robot, tool and welded phantoms (registered with ``scene_graph``).
        scene_graph: Its SceneGraph (for geometry queries).
        diagram: The Diagram of the two, for fixtures that query geometry.
        scene: The model instances.
        q0: The initial joint positions (rad or m).
        task_frames: The scenario's task frames, by name.
    """

    plant: MultibodyPlant
    scene_graph: SceneGraph
    scene: object
    q0: np.ndarray
    task_frames: dict
    diagram: object = None


def MakeControlModel(scenario) -> ControlModel:
    """Builds the controller's plant from the scenario and resolves q0 and the task frames."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    scene = AddScene(plant, scenario, scene_graph=scene_graph)
    q0 = InitialPositions(plant, scenario)
    frames = {
        f.name: TaskFrame(f.name, f.frame, f.offset.GetDeterministicValue(), axis_F=tuple(f.axis))
        for f in scenario.task_frames
    }
    diagram = builder.Build()
    diagram.set_name("control_model")
    return ControlModel(plant, scene_graph, scene, q0, frames, diagram)


@dataclass
class Simulation:
    """A built Diagram and the handles a runner needs.

    Attributes:
        diagram: The Diagram.
        model: The controller's :class:`ControlModel`.
        task: The :class:`~vf_drake.tasks.base.Task`.
        controller: The :class:`~vf_drake.controller.VirtualFixtureController`.
        logger: The VectorLogSink of every logged signal, side by side.
        log_layout: Signal name → its columns in ``logger``'s data (see :mod:`vf_drake.logs`).
        visualizer: The MeshcatVisualizer, or None.
        sim_plant: The dynamic plant, or None in kinematic and lcm modes.
        hardware: The robot's :class:`~vf_drake.robot_lcm.LcmRobot` in lcm mode, else None.
    """

    diagram: object
    model: ControlModel
    task: object
    controller: VirtualFixtureController
    logger: object = None
    log_layout: dict = field(default_factory=dict)
    visualizer: object = None
    sim_plant: object = None
    hardware: object = None


def MakeDiagram(scenario, *, meshcat=None, seed: int | None = None, input_source: str = ""):
    """Returns the Diagram of ``scenario`` (see the module docstring).

    Args:
        scenario: A loaded :class:`~vf_drake.scenario.Scenario`.
        meshcat: A ``pydrake.geometry.Meshcat`` to draw in, or None (no browser needed).
        seed: The surgeon's seed; the scenario's by default.
        input_source: Overrides ``scenario.input.source`` (``force``, ``joystick``,
            ``master`` or ``script``).
    """
    return BuildSimulation(scenario, meshcat=meshcat, seed=seed, input_source=input_source).diagram


def BuildSimulation(scenario, *, meshcat=None, seed=None, input_source="") -> Simulation:
    """Like :func:`MakeDiagram`, and returns the :class:`Simulation` handles too."""
    seed = scenario.seed if seed is None else seed
    model = MakeControlModel(scenario)
    plant = model.plant
    n = plant.num_positions()
    h = scenario.control_period
    task = MakeTask(
        scenario.task,
        TaskContext(plant, model.q0, model.task_frames, scenario.surgeon, model.diagram),
    )
    # The scenario's keep_clear fixtures join every phase of the task.
    clear = [
        BuildKeepClear(c, plant, model.scene, field_name=f"keep_clear[{i}]")
        for i, c in enumerate(scenario.keep_clear)
    ]
    phases = AddToPhases(task.phases(), clear)

    builder = DiagramBuilder()
    limits = ControlJointLimits(scenario, plant)
    controller = builder.AddNamedSystem(
        "controller",
        VirtualFixtureController(
            plant,
            phases=phases,
            control_period=h,
            joint_limits=limits,
            command_frame=task.command_frame(),
            solver=scenario.solver,
            safety=scenario.safety,
            diagram=model.diagram,
            step_from=scenario.plant.step_start(),
            resync_steps=scenario.plant.resync_steps,
            wall_clock=scenario.plant.mode == "lcm",
        ),
    )

    hardware = None
    if scenario.plant.mode == "lcm":
        # The measured state is NaN while stale: the simulated hand and the views follow the
        # command (finite always) instead.
        hardware, scene_graph, robot_state = _AddLcmRobot(builder, scenario, controller)
        measured = hardware.receiver.GetOutputPort("robot_state")
        sim_plant = None
    else:
        robot_state, scene_graph, sim_plant = AddSimulatedRobot(
            builder, scenario, controller.GetOutputPort("joint_state_command"), n
        )
        if sim_plant is not None and joint_names(sim_plant) != joint_names(plant):
            raise RuntimeError("the simulated and the controller's plants disagree on the joints")
        measured = robot_state
        if scenario.noise.encoder > 0:
            measured, _ = AddEncoderNoise(builder, robot_state, n, scenario.noise.encoder, h)
        builder.Connect(measured, controller.GetInputPort("robot_state"))

    surgeon = builder.AddNamedSystem(
        "surgeon", SimulatedSurgeon(task, plant, scenario.surgeon, seed=seed)
    )
    builder.Connect(robot_state, surgeon.GetInputPort("robot_state"))
    source = input_source or scenario.input.source
    inputs = AddInputSource(
        builder, source, scenario, surgeon, plant, task, robot_state, meshcat=meshcat, seed=seed
    )
    user_input = inputs.user_input
    builder.Connect(user_input, controller.GetInputPort("user_input"))
    builder.Connect(inputs.user_input_valid, controller.GetInputPort("user_input_valid"))
    for name in ("relax", "user_input_fault"):  # the ports a source may not have
        if getattr(inputs, name) is not None:
            builder.Connect(getattr(inputs, name), controller.GetInputPort(name))

    if len(phases) > 1:
        sequencer = builder.AddNamedSystem("sequencer", Sequencer(phases, period=h))
        builder.Connect(
            controller.GetOutputPort("goal_errors"), sequencer.GetInputPort("goal_errors")
        )
        phase = sequencer.GetOutputPort("phase")
        builder.Connect(phase, controller.GetInputPort("phase"))
        builder.Connect(phase, surgeon.GetInputPort("phase"))
    else:
        phase = builder.AddNamedSystem("phase", ConstantVectorSource([0.0])).get_output_port()

    signals = {
        "state": measured,
        "q_cmd": controller.GetOutputPort("joint_position_command"),
        "status": controller.GetOutputPort("status"),
        "fixture_errors": controller.GetOutputPort("fixture_errors"),
        "goal_errors": controller.GetOutputPort("goal_errors"),
        "user_input": user_input,
        "input_valid": inputs.user_input_valid,
        "phase": phase,
        "twist": surgeon.GetOutputPort("twist"),
        "intent": surgeon.GetOutputPort("intent"),
        "tremor": surgeon.GetOutputPort("tremor"),
    }
    # One log of every signal, side by side: one publish per tick instead of one per signal.
    sizes = [port.size() for port in signals.values()]
    mux = builder.AddNamedSystem("log.signals", Multiplexer(sizes))
    for i, port in enumerate(signals.values()):
        builder.Connect(port, mux.get_input_port(i))
    logger = LogVectorOutput(mux.get_output_port(), builder, publish_period=h)
    logger.set_name("log")
    offsets = np.cumsum([0, *sizes])
    layout = {name: slice(a, b) for name, a, b in zip(signals, offsets[:-1], offsets[1:])}

    visualizer = None
    if meshcat is not None:
        from vf_drake.clearance.visualizer import AddClearanceVisualizer
        from vf_drake.visualization import FixtureVisualizer

        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        )
        view = builder.AddNamedSystem(
            "fixture_visualizer",
            FixtureVisualizer(meshcat, task, plant, phases=[p.name for p in phases]),
        )
        builder.Connect(robot_state, view.GetInputPort("robot_state"))
        builder.Connect(phase, view.GetInputPort("phase"))
        AddClearanceVisualizer(builder, meshcat, phases, model, robot_state)

    diagram = builder.Build()
    diagram.set_name(scenario.name or "vf_drake")
    return Simulation(
        diagram, model, task, controller, logger, layout, visualizer, sim_plant, hardware
    )


def _AddLcmRobot(builder, scenario, controller):
    """The robot over LCM; returns (its :class:`~vf_drake.robot_lcm.LcmRobot`, a SceneGraph
    showing the scene at the controller's command, the commanded state [q_cmd; 0] port)."""
    from vf_drake.lcm_bus import OpenLcm
    from vf_drake.robot_lcm import AddLcmRobot

    config = scenario.plant
    robot = AddLcmRobot(
        builder,
        controller,
        OpenLcm(config.lcm_url, "plant.lcm_url"),
        state_channel=config.state_channel,
        command_channel=config.command_channel,
        timeout=config.state_timeout or None,
    )
    n = controller.problem.plant.num_positions()
    commanded = builder.AddNamedSystem("commanded_state", Multiplexer([n, n]))
    builder.Connect(
        controller.GetOutputPort("joint_position_command"), commanded.get_input_port(0)
    )
    still = builder.AddNamedSystem("commanded_state.velocity", ConstantVectorSource(np.zeros(n)))
    builder.Connect(still.get_output_port(), commanded.get_input_port(1))
    scene_graph = _AddViewedScene(builder, scenario, commanded.get_output_port())
    return robot, scene_graph, commanded.get_output_port()


def _AddViewedScene(builder, scenario, state_port):
    """A SceneGraph of the scenario's scene, its robot posed by ``state_port`` ([q; v]) alone
    (no dynamics: the kinematic robot's and the real robot's view); returns the SceneGraph."""
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    view_plant = MultibodyPlant(0.0)
    view_plant.RegisterAsSourceForSceneGraph(scene_graph)
    AddScene(view_plant, scenario, scene_graph=scene_graph)
    to_pose = builder.AddNamedSystem(
        "robot_pose", MultibodyPositionToGeometryPose(view_plant, input_multibody_state=True)
    )
    builder.Connect(state_port, to_pose.get_input_port())
    builder.Connect(
        to_pose.get_output_port(), scene_graph.get_source_pose_port(view_plant.get_source_id())
    )
    to_pose.view_plant = view_plant  # keeps the plant alive as long as the diagram
    return scene_graph


def ControlJointLimits(scenario, plant) -> JointLimits:
    """The controller's joint limits for the scenario's robot: the model's, with the scenario's
    ``robot.rate_limits``, ``rate_scale`` and ``regularization``.

    Raises:
        ScenarioError: naming the scenario's file, if a joint has no rate limit (the model
            has none, nor ``rate_limits``), or ``rate_limits`` names no joint of the robot or
            is above the model's own limit of a joint.
    """
    robot = scenario.robot
    origin = getattr(scenario, "source_path", "")
    rates = {}
    for name, value in (robot.rate_limits or {}).items():
        try:  # looked up and checked here, so that the message names this entry's key
            index = joint_position_index(plant, name)
            CheckRateLimit(plant, index, value)
            rates[index] = value
        except FixtureError as e:
            where = f"{origin}: " if origin else ""
            raise ScenarioError(f"{where}field 'robot.rate_limits.{name}': {e}") from None
    try:
        return JointLimits.FromPlant(
            plant,
            rate_scale=robot.rate_scale,
            regularization=robot.regularization,
            rates=rates,
        )
    except FixtureError as e:
        raise ScenarioError(f"{origin}: field 'robot': {e}" if origin else str(e)) from None


def AddSimulatedRobot(builder, scenario, command_port, n: int):
    """Adds the scenario's simulated robot, driven by a joint set-point.

    Args:
        builder: The DiagramBuilder.
        scenario: The :class:`~vf_drake.scenario.Scenario` (its plant mode, robot and scene).
        command_port: The set-point [q_d; v_d] (rad, m; rad/s, m/s), size 2n — the
            controller's ``joint_state_command``.
        n: The robot's number of joints.

    Returns:
        (the true state port [q; v], the SceneGraph, the dynamic MultibodyPlant or None in
        kinematic mode).
    """
    if scenario.plant.mode == "kinematic":
        robot = builder.AddNamedSystem("robot", KinematicRobot(n))
        builder.Connect(command_port, robot.GetInputPort("joint_state_command"))
        scene_graph = _AddViewedScene(builder, scenario, robot.GetOutputPort("state"))
        return robot.GetOutputPort("state"), scene_graph, None

    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, scenario.plant.time_step)
    plant.set_name("plant")
    scene = AddScene(plant, scenario, scene_graph=scene_graph, actuate_every_joint=True)
    _RemoveSimulatedContact(plant, scene_graph, scene, scenario.plant.self_contact)
    for instance in (scene.robot, scene.tool):
        if instance is not None:
            _AddServo(builder, plant, instance, command_port, scenario.plant.pd)
    feedforward = AddServoFeedforward(
        builder,
        plant,
        plant.get_state_output_port(),
        command_port,
        gravity=scenario.plant.gravity_compensation,
    )
    builder.Connect(feedforward, plant.get_actuation_input_port())
    return plant.get_state_output_port(), scene_graph, plant


def _AddServo(builder, plant, instance, command_port, gains) -> None:
    """The PD servo of ``instance``'s actuators, driven by the set-point [q_d; v_d] of every
    joint (the plant's position order).

    The instance's desired-state port takes its actuated joints in the actuators' order, which
    a URDF's ``<transmission>`` list sets and need not be the joints' order; a selector matrix
    picks each actuator's joint out of the set-point.
    """
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices(instance)]
    if not actuators:
        return
    for actuator in actuators:
        _, kp, kd = gains.of(actuator.joint())
        actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))
    selector = plant.MakeStateSelectorMatrix([a.joint().index() for a in actuators])
    name = plant.GetModelInstanceName(instance)
    pick = builder.AddNamedSystem(f"servo_setpoint.{name}", MatrixGain(selector))
    builder.Connect(command_port, pick.get_input_port())
    builder.Connect(pick.get_output_port(), plant.get_desired_state_input_port(instance))


def _RemoveSimulatedContact(plant, scene_graph, scene, self_contact: bool):
    """Virtual fixtures shape motion; contact with the phantoms is not simulated, and contact
    among the robot's and tool's own geometry only with ``self_contact``.

    The geometry loses its proximity role in the simulated plant's SceneGraph (it keeps its
    illustration): filtered out instead, SceneGraph would still move and sort it every step —
    35 µs a step for the sinus phantom's 87 pieces, a third of the plant's own step, and up to
    18 µs for a robot's and its tool's own (2.5 µs for the serial arm's 13 pieces, 11–18 µs for
    the Steady Hand's 34–51). The controller's model keeps its own copy for the clearance
    queries.
    """
    source = plant.get_source_id()
    instances = list(scene.phantoms.values())
    if not self_contact:
        instances += [scene.robot] + ([] if scene.tool is None else [scene.tool])
    for instance in instances:
        for index in plant.GetBodyIndices(instance):
            for geometry in plant.GetCollisionGeometriesForBody(plant.get_body(index)):
                scene_graph.RemoveRole(source, geometry, Role.kProximity)
