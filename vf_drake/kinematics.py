"""Task frames: frames fixed to a robot body, with the axis the fixtures constrain.

A :class:`TaskFrame` is a description (names and numbers, loadable from YAML). Bound to a
MultibodyPlant it becomes a :class:`TaskFrameEvaluator`, which gives, from a plant context, the
frame's :class:`FrameKinematics`: its pose, its axis in world and its 6×n spatial Jacobian with
respect to the joint increments Δq.

Spatial vectors follow Drake's order [ω; v] (rotation first); the paper writes [p; r].
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import (
    FrameIndex,
    JacobianWrtVariable,
    JointIndex,
    ModelInstanceIndex,
)

from vf_drake.checks import finite_vector, real_array
from vf_drake.errors import FixtureError, ModelError, format_choices
from vf_drake.geometry import unit


@dataclass(frozen=True, eq=False)
class TaskFrame:
    """A frame F fixed to a robot body, and a unit axis l̂ in it (the paper's task frame {i}).

    Attributes:
        name: Unique name of the task frame, e.g. ``"tool_tip"``.
        parent_frame: Name of a body or frame of the plant that F is fixed to, e.g. ``"tool"``
            or ``"needle_tip"``.
        X_PF: Pose of F in the parent frame P (m). Identity by default.
        axis_F: The axis l̂ expressed in F (unit 3-vector); +z by default, the tool axis.
        model_instance: Name of the model instance holding ``parent_frame``, when the name is
            ambiguous; ``None`` searches every instance.
    """

    name: str
    parent_frame: str
    X_PF: RigidTransform = field(default_factory=RigidTransform)
    axis_F: tuple = (0.0, 0.0, 1.0)
    model_instance: str | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise FixtureError(f"a TaskFrame needs a non-empty name; got {self.name!r}")
        where = f"TaskFrame '{self.name}'"
        if not isinstance(self.parent_frame, str) or not self.parent_frame:
            raise FixtureError(
                f"{where}: parent_frame must be a frame's name; got {self.parent_frame!r}"
            )
        if not isinstance(self.X_PF, RigidTransform):
            raise FixtureError(
                f"{where}: X_PF must be a RigidTransform; got {type(self.X_PF).__name__}"
            )
        if self.model_instance is not None and not isinstance(self.model_instance, str):
            raise FixtureError(
                f"{where}: model_instance must be a model's name or None; got "
                f"{self.model_instance!r}"
            )
        axis = unit(finite_vector(self.axis_F, f"{where} axis_F"), name=f"{where} axis_F")
        object.__setattr__(self, "axis_F", tuple(float(a) for a in axis))

    def _key(self) -> tuple:
        # X_PF by value: pydrake's RigidTransform compares by identity.
        pose = tuple(self.X_PF.GetAsMatrix34().ravel().tolist())
        return (self.name, self.parent_frame, pose, self.axis_F, self.model_instance)

    def __eq__(self, other) -> bool:
        if not isinstance(other, TaskFrame):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


@dataclass
class FrameKinematics:
    """The kinematics of a task frame F at one configuration q.

    Attributes:
        p_WF: Position of F's origin in world (m), shape (3,).
        R_WF: Orientation of F in world, shape (3, 3).
        axis_W: The task frame's axis l̂ expressed in world (unit), shape (3,).
        J_WF: Spatial velocity Jacobian of F's origin in world, rows [ω; v], shape (6, n), with
            respect to the joint increments Δq (rad or m per joint); None from
            :meth:`TaskFrameEvaluator.CalcPose`.
    """

    p_WF: np.ndarray
    R_WF: np.ndarray
    axis_W: np.ndarray
    J_WF: np.ndarray | None


class TaskFrameEvaluator:
    """A :class:`TaskFrame` resolved in one MultibodyPlant.

    The plant's joints must all be 1-DoF (revolute or prismatic), so that q̇ = v and the Jacobian
    with respect to v is also the Jacobian with respect to Δq.
    """

    def __init__(self, plant, task_frame: TaskFrame):
        self.task_frame = task_frame
        self._plant = plant
        parent = _find_frame(plant, task_frame.parent_frame, task_frame.model_instance)
        self._body_frame = parent.body().body_frame()
        self._body = parent.body()
        X_BF = parent.GetFixedPoseInBodyFrame() @ task_frame.X_PF
        self._X_BF = X_BF
        self._p_BoFo_B = X_BF.translation().copy()
        self._axis_F = np.array(task_frame.axis_F)
        self._world = plant.world_frame()

    @property
    def name(self) -> str:
        return self.task_frame.name

    @property
    def body(self):
        """The plant body the frame is fixed to."""
        return self._body

    def Calc(self, plant_context) -> FrameKinematics:
        """Returns the frame's kinematics at the positions set in ``plant_context``."""
        pose = self.CalcPose(plant_context)
        pose.J_WF = self._plant.CalcJacobianSpatialVelocity(
            plant_context,
            JacobianWrtVariable.kV,
            self._body_frame,
            self._p_BoFo_B,
            self._world,
            self._world,
        )
        return pose

    def CalcPose(self, plant_context) -> FrameKinematics:
        """The frame's pose and axis at the positions set in ``plant_context``, without the
        Jacobian (``J_WF`` None): what a simulated hand needs to aim (3.9 µs, not 5.6)."""
        # X_WF composed in C++ and copied out once: [R_WF | p_WF], shape (3, 4).
        X_WF = self._plant.EvalBodyPoseInWorld(plant_context, self._body) @ self._X_BF
        X_WF = X_WF.GetAsMatrix34()
        R_WF = X_WF[:, :3]
        return FrameKinematics(X_WF[:, 3], R_WF, R_WF @ self._axis_F, None)


def SetFinitePositions(plant, plant_context, q) -> bool:
    """``plant.SetPositions(plant_context, q)`` if every entry of q is finite, and whether it
    was: Drake's ``SetPositions`` aborts the process on a NaN (a measured state that went
    stale over LCM reads as NaN), so a system that reads a state port sets it only so."""
    if not math.isfinite(float(np.sum(q))):
        return False
    plant.SetPositions(plant_context, q)
    return True


def checked_positions(q, n: int) -> np.ndarray:
    """q as a float array of shape (n,), for ``SetPositions``.

    Raises:
        FixtureError: q has another shape (Drake's ``SetPositions`` would abort the process),
            or is not real numbers (a complex q is refused, not cast).
    """
    try:
        q = real_array(q)
    except (TypeError, ValueError):
        raise FixtureError(f"q must be {n} real numbers (rad or m); got {q!r:.80}") from None
    if q.shape != (n,):
        raise FixtureError(f"q must have shape ({n},); got {q.shape}")
    return q


def _find_frame(plant, name: str, model_instance: str | None):
    """Returns the plant frame (or body frame) called ``name`` (``model::frame`` to name its
    model instance), with a clear error if it is absent or several models have one."""
    if model_instance is None and "::" in name:
        model_instance, _, name = name.rpartition("::")
    owners = [
        ModelInstanceIndex(i)
        for i in range(plant.num_model_instances())
        if plant.HasFrameNamed(name, ModelInstanceIndex(i))
    ]
    if model_instance is not None:
        if not plant.HasModelInstanceNamed(model_instance):
            instances = [
                plant.GetModelInstanceName(ModelInstanceIndex(i))
                for i in range(plant.num_model_instances())
            ]
            raise ModelError(
                f"no model instance '{model_instance}'; valid choices: {format_choices(instances)}"
            )
        instance = plant.GetModelInstanceByName(model_instance)
        if plant.HasFrameNamed(name, instance):
            return plant.GetFrameByName(name, instance)
        if owners:
            models = [plant.GetModelInstanceName(i) for i in owners]
            raise ModelError(
                f"no body or frame named '{name}' in model '{model_instance}'; it is in "
                f"{format_choices(models)}"
            )
    else:
        if len(owners) == 1:
            return plant.GetFrameByName(name, owners[0])
        if owners:
            scoped = [f"{plant.GetModelInstanceName(i)}::{name}" for i in owners]
            raise ModelError(
                f"a frame named '{name}' is in several models; name one: {format_choices(scoped)}"
            )
    raise ModelError(
        f"no body or frame named '{name}' in the plant; "
        f"valid choices: {format_choices(frame_names(plant))}"
    )


def frame_names(plant) -> list[str]:
    """Returns the names of the plant's frames a user would name, sorted: every body's and
    every frame of a model file, without the world's, a model's own (``__model__``) or the
    offset frames Drake makes for joints (``elbow_parent``, ``*_welds_to_*``)."""
    joint_frames = set()
    for i in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(i))
        joint_frames |= {joint.frame_on_parent().index(), joint.frame_on_child().index()}
    names = set()
    for i in range(plant.num_frames()):
        frame = plant.get_frame(FrameIndex(i))
        if frame.index() in joint_frames and not frame.is_body_frame():
            continue
        names.add(frame.name())
    return sorted(names - {"world", "", "__model__"})


#: The joint types whose positions' rates are their velocities (q̇ = v), so that a step is
#: Δq = v·h along the Jacobian in v. A ball or RPY joint's q̇ are angle rates, not its
#: angular velocity; a quaternion joint has 4 positions for 3 velocities.
STEPPABLE_JOINT_TYPES = ("revolute", "prismatic", "planar", "universal", "screw", "weld")


def check_one_dof_joints(plant) -> None:
    """Raises ``ModelError`` unless the plant is finalized, has a joint to control and q̇ = v
    for it (every joint of a type in :data:`STEPPABLE_JOINT_TYPES`), naming the first joint
    that is not."""
    if not plant.is_finalized():
        raise ModelError("the controlled plant must be finalized first (plant.Finalize())")
    if plant.num_positions() == 0:
        raise ModelError(
            "the controlled plant has no joints to control (every body is welded to the world)"
        )
    for i in plant.GetJointIndices():
        joint = plant.get_joint(i)
        if joint.type_name() not in STEPPABLE_JOINT_TYPES:
            model = plant.GetModelInstanceName(joint.model_instance())
            raise ModelError(
                f"joint '{model}::{joint.name()}' is of type '{joint.type_name()}' "
                f"({joint.num_positions()} positions, {joint.num_velocities()} velocities), "
                "whose position rates are not its velocities; virtual fixtures step "
                f"{', '.join(STEPPABLE_JOINT_TYPES[:-2])} and screw joints. Weld it (a floating "
                "base, say), or give the controller a plant of the robot alone (a free needle "
                "or phantom left out)"
            )
    if plant.num_positions() != plant.num_velocities():  # a joint type Drake adds later
        raise ModelError(
            "the controlled plant has joints with quaternion or multi-DoF positions "
            f"(num_positions {plant.num_positions()} ≠ num_velocities {plant.num_velocities()}); "
            "virtual fixtures need revolute or prismatic joints, weld any floating base"
        )


def joint_names(plant, *, scoped: bool = False) -> list[str]:
    """Returns the name of the joint that owns each position of the plant, shape (nq,).

    A joint whose name another model instance's joint also has (two copies of one arm) is
    named ``model::joint``; a unique one by its name alone, or also so with ``scoped=True``.
    A joint of several positions gets ``_0``, ``_1``, … after its name.
    """
    joints = [plant.get_joint(JointIndex(i)) for i in range(plant.num_joints())]
    counts = {}
    for joint in joints:
        counts[joint.name()] = counts.get(joint.name(), 0) + 1
    names = [f"q{i}" for i in range(plant.num_positions())]
    for joint in joints:
        name = joint.name()
        if scoped or counts[name] > 1:
            name = f"{plant.GetModelInstanceName(joint.model_instance())}::{name}"
        for k in range(joint.num_positions()):
            suffix = f"_{k}" if joint.num_positions() > 1 else ""
            names[joint.position_start() + k] = name + suffix
    return names


def joint_position_index(plant, name: str) -> int:
    """The index in q of the joint position called ``name``: a name of :func:`joint_names`, or
    ``model::joint`` for any joint.

    Raises:
        FixtureError: No joint has that name (the valid names are listed), or joints of
            several models do (their scoped names are listed).
    """
    names = joint_names(plant)
    if name in names:
        return names.index(name)
    scoped = joint_names(plant, scoped=True)
    if name in scoped:
        return scoped.index(name)
    several = [s for s, plain in zip(scoped, names) if s == plain and s.endswith(f"::{name}")]
    if several:
        raise FixtureError(
            f"joint '{name}' is in several models; name one: {format_choices(several)}"
        )
    raise FixtureError(f"no joint '{name}'; valid choices: {format_choices(names)}")
