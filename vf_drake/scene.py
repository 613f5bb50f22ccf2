"""The scene of a scenario in a MultibodyPlant: robot, tool and phantoms, welded in place.

The same function builds every plant a run needs — the controller's model (continuous, for
kinematics and geometry queries), the visualised kinematic robot, and the dynamic simulation —
so their joints are the same joints in the same order.
"""

import contextlib
import functools
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from vf_drake.checks import pose
from vf_drake.clearance.moving_half_spaces import MovingHalfSpaceMessage, MovingHalfSpaces
from vf_drake.errors import FixtureError, ModelError, ScenarioError, first_line, format_choices
from vf_drake.kinematics import _find_frame, joint_names, joint_position_index
from vf_drake.model_paths import MODELS_DIR, PACKAGE_NAME, MakeParser


@dataclass
class Scene:
    """The model instances a scenario added to a plant.

    Attributes:
        plant: The plant (finalized by :func:`AddScene`).
        robot: The robot's model instance.
        tool: The tool's model instance, or None.
        phantoms: Phantom key (from the scenario) → model instance.
    """

    plant: MultibodyPlant
    robot: ModelInstanceIndex
    tool: ModelInstanceIndex | None
    phantoms: dict


def check_model_reference(ref: str, field: str, origin: str, base: Path) -> None:
    """Raises ScenarioError unless ``ref`` names an existing model file, within its package."""
    if not ref:
        raise ScenarioError(f"{origin}: field '{field}': a model file or package:// URL is needed")
    try:
        path = model_path(ref, base)
    except ModelError as e:
        raise ScenarioError(f"{origin}: field '{field}': {e}") from None
    if not path.is_file():
        raise ScenarioError(f"{origin}: field '{field}': no model file at '{ref}' ({path})")


def model_path(ref: str, base: Path) -> Path:
    """Returns the file a model reference names.

    ``package://vf_drake/...`` resolves inside ``models/`` and may not climb out of it; other
    strings are file paths, relative to ``base`` (the scenario's folder) unless absolute.
    """
    if ref.startswith("package://"):
        rest = ref[len("package://") :]
        package, _, inner = rest.partition("/")
        if package != PACKAGE_NAME:
            raise ModelError(
                f"unknown package '{package}' in '{ref}' (no network here); "
                f"valid choices: '{PACKAGE_NAME}', or a file path"
            )
        root = MODELS_DIR.resolve()
        path = (root / inner).resolve()
        if root not in path.parents:
            raise ModelError(f"'{ref}' escapes its package folder")
        return path
    if "://" in ref:
        raise ModelError(f"'{ref}': only package://{PACKAGE_NAME}/... URLs and file paths work")
    path = Path(ref)
    return path if path.is_absolute() else (base / path)


def _naming_the_file(function):
    """Prefixes a ModelError or ScenarioError raised by ``function`` with the scenario's file.

    ``function``'s second argument is the scenario; its ``source_path`` (set by LoadScenario)
    is the file. A message that already starts with it is left as it is.
    """

    @functools.wraps(function)
    def wrapper(plant, scenario, *args, **kwargs):
        try:
            return function(plant, scenario, *args, **kwargs)
        except (ModelError, ScenarioError) as e:
            origin = getattr(scenario, "source_path", "")
            if not origin or str(e).startswith(origin):
                raise
            raise type(e)(f"{origin}: {e}") from None

    return wrapper


@_naming_the_file
def AddScene(
    plant: MultibodyPlant,
    scenario,
    *,
    scene_graph: SceneGraph | None = None,
    actuate_every_joint: bool = False,
) -> Scene:
    """Adds the scenario's robot, tool and phantoms to ``plant``, welds them, and finalizes.

    Args:
        plant: An empty MultibodyPlant.
        scenario: The scenario whose models to add.
        scene_graph: The plant's SceneGraph. Given, the scene's collision geometry is checked
            for half-spaces that SceneGraph would move (see ``MovingHalfSpaces``).
        actuate_every_joint: Give each robot or tool joint that has no actuator one (no effort
            limit), named ``JOINT_servo``: a URDF without ``<transmission>`` or an SDFormat
            joint without ``<effort>`` has none, and the simulated robot must servo every joint
            the controller commands.

    Raises:
        ModelError: A model file does not parse, a named frame or body is missing, or a model
            has a half-space collision geometry on one of its bodies.
    """
    from vf_drake.scenario import ScenarioFolder

    base = ScenarioFolder(scenario)
    registered = plant.geometry_source_is_registered()
    parser = MakeParser(plant, None if registered else scene_graph)
    parser.SetAutoRenaming(True)

    robot = _add_model(parser, scenario.robot.model, base, "robot.model")
    base_frame = _frame(plant, scenario.robot.base_frame, robot, "robot.base_frame")
    plant.WeldFrames(
        plant.world_frame(), base_frame, _pose(scenario.robot.base_pose, "robot.base_pose")
    )

    tool = None
    if scenario.tool.model:
        tool = _add_model(parser, scenario.tool.model, base, "tool.model")
        flange = _frame(plant, scenario.robot.flange_frame, robot, "robot.flange_frame")
        plant.WeldFrames(flange, _frame(plant, scenario.tool.body, tool, "tool.body"))

    phantoms = {}
    for key, phantom in scenario.phantoms.items():
        instance = _add_model(parser, phantom.model, base, f"phantoms.{key}.model")
        bodies = plant.GetBodyIndices(instance)
        if phantom.body:
            frame = _frame(plant, phantom.body, instance, f"phantoms.{key}.body")
        elif bodies:
            frame = plant.get_body(bodies[0]).body_frame()
        else:
            raise ModelError(f"phantoms.{key}: the model '{phantom.model}' has no body")
        X_WB = _pose(phantom.pose, f"phantoms.{key}.pose")
        if not _welded_to_world(plant, instance):
            plant.WeldFrames(plant.world_frame(), frame, X_WB)
        elif not X_WB.IsExactlyIdentity():
            raise ModelError(
                f"phantoms.{key}: the model '{phantom.model}' is already welded to the world by "
                f"its file (an SDF <static> model), so phantoms.{key}.pose cannot place it; "
                "remove one of the two"
            )
        phantoms[key] = instance
    if actuate_every_joint:
        _AddMissingActuators(plant, [robot] + ([] if tool is None else [tool]))
    plant.Finalize()
    if scene_graph is not None and (moving := MovingHalfSpaces(scene_graph.model_inspector())):
        raise ModelError(MovingHalfSpaceMessage(moving))
    for i, task_frame in enumerate(scenario.task_frames):
        if not task_frame.frame:
            continue
        try:
            frame = _find_frame(plant, task_frame.frame, None)
        except ModelError as e:
            raise ModelError(f"task_frames[{i}].frame: {e}") from None
        if plant.IsAnchored(frame.body()):
            # Its Jacobian is zero: every fixture on it would hold as near-singular.
            raise ModelError(
                f"task_frames[{i}].frame: '{task_frame.frame}' is fixed to the world (no joint "
                "moves it); a task frame must be on the robot's moving links or the tool"
            )
    return Scene(plant, robot, tool, phantoms)


def _AddMissingActuators(plant: MultibodyPlant, instances) -> None:
    """An actuator (no effort limit) on each moving joint of ``instances`` that has none."""
    actuated = {
        plant.get_joint_actuator(index).joint().index()
        for index in plant.GetJointActuatorIndices()
    }
    for instance in instances:
        for index in plant.GetJointIndices(instance):
            joint = plant.get_joint(index)
            if joint.num_velocities() and index not in actuated:
                plant.AddJointActuator(f"{joint.name()}_servo", joint)


@_naming_the_file
def InitialPositions(plant: MultibodyPlant, scenario) -> np.ndarray:
    """Returns q0 (rad or m): the plant's default positions with the scenario's overrides.

    Raises:
        ScenarioError: An unknown joint name (the valid names are listed), a value outside
            the joint's limits, or a joint left at a default position outside them.
    """
    names = joint_names(plant)
    q0 = plant.GetDefaultPositions().copy()
    lower = plant.GetPositionLowerLimits()
    upper = plant.GetPositionUpperLimits()
    for joint, value in scenario.robot.initial_positions.items():
        try:
            i = joint_position_index(plant, joint)
        except FixtureError as e:
            raise ScenarioError(f"field 'robot.initial_positions.{joint}': {e}") from None
        if not lower[i] <= value <= upper[i]:
            raise ScenarioError(
                f"field 'robot.initial_positions.{joint}': {value:g} is outside the joint's "
                f"limits [{lower[i]:g}, {upper[i]:g}]"
            )
        q0[i] = value
    outside = [
        f"{names[i]} at {q0[i]:g}, limits [{lower[i]:g}, {upper[i]:g}]"
        for i in np.flatnonzero(~((lower <= q0) & (q0 <= upper)))
    ]
    if outside:
        # A joint the file leaves unset starts at the model's default position (often 0).
        raise ScenarioError(
            "field 'robot.initial_positions': the model's default positions are outside the "
            f"joints' limits ({'; '.join(outside)}); set them in robot.initial_positions"
        )
    return q0


def _add_model(parser, ref: str, base: Path, field: str):
    path = model_path(ref, base)
    with _HeldDrakeLog() as log:
        try:
            instances = parser.AddModels(file_name=str(path))
        except RuntimeError as e:
            raise ModelError(f"{field}: '{ref}' does not load: {first_line(e)}") from None
        except SystemExit as e:
            # pydrake raises SystemExit where Drake fails an internal check: e.g. on an OBJ
            # face that names a vertex the file lacks, of which the parser had warned.
            warned = [r.getMessage() for r in log if r.levelno >= logging.WARNING]
            reason = " ".join(" ".join(dict.fromkeys(warned or [str(e)])).split())
            raise ModelError(f"{field}: '{ref}' does not load: {reason}") from None
    if not instances:
        raise ModelError(f"{field}: '{ref}' holds no model")
    return instances[0]


@contextlib.contextmanager
def _HeldDrakeLog():
    """Holds what Drake logs while the block runs (the list of records it yields): passed on
    to the log when the block completes, dropped when it raises (its error then says it)."""
    records = []
    handler = logging.Handler()
    handler.emit = records.append
    logger = logging.getLogger("drake")
    propagate, logger.propagate = logger.propagate, False
    logger.addHandler(handler)
    try:
        yield records
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
    for record in records:
        logger.handle(record)


def _welded_to_world(plant, instance) -> bool:
    """True if the model's file already joined one of its bodies to the world (SDF <static>)."""
    world = plant.world_body().index()
    return any(
        plant.get_joint(j).parent_body().index() == world for j in plant.GetJointIndices(instance)
    )


def _frame(plant, name: str, instance, field: str):
    if plant.HasFrameNamed(name, instance):
        return plant.GetFrameByName(name, instance)
    if plant.HasBodyNamed(name, instance):
        return plant.GetBodyByName(name, instance).body_frame()
    frames = sorted({plant.get_frame(i).name() for i in plant.GetFrameIndices(instance)} - {""})
    raise ModelError(
        f"{field}: no frame '{name}' in model '{plant.GetModelInstanceName(instance)}'; "
        f"valid choices: {format_choices(frames)}"
    )


def _pose(transform, field: str) -> RigidTransform:
    """The scenario's pose ``field``, checked (:func:`vf_drake.checks.pose`): a Scenario built
    in Python reaches here without :func:`~vf_drake.scenario.CheckScenario`."""

    def fail(name, message):
        raise ScenarioError(f"field '{name}': {message}")

    pose(fail, field, transform)
    return transform.GetDeterministicValue()
