"""An MJCF (MuJoCo XML) copy of a Drake plant's kinematic tree, for peers that run on MuJoCo.

The benchmark compares vf_drake with mink, which needs a MuJoCo model of the same robot.
:func:`ExportMjcf` writes one from the finalized MultibodyPlant itself — bodies nested as in the
plant's tree, each at its pose in its parent at q = 0, revolute joints as hinges and prismatic
joints as slides with their axes, anchor points and position limits, welds as rigid nesting,
each body's mass and inertia, and the plant's named frames as sites — so both libraries see the
same kinematics (the test checks the tool tip to 1e-9 m at random q). No geometry is exported:
the peers need kinematics only.
"""

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex, FrameIndex, JointIndex

from vf_drake.errors import ModelError

#: Drake joint types and the MJCF joint type each becomes (welds nest bodies rigidly).
_JOINT_TYPES = {"revolute": "hinge", "prismatic": "slide", "weld": None}


@dataclass
class MjcfModel:
    """An exported MJCF model and how its coordinates map onto the plant's.

    Attributes:
        xml: The MJCF document (a string for ``mujoco.MjModel.from_xml_string``).
        joint_names: The MuJoCo joints in qpos order (names as in the plant).
        position_indices: For each MuJoCo qpos entry i, the plant position index it copies:
            ``q_mujoco = q_drake[position_indices]``, shape (n,).
        site_names: Plant frame name → MuJoCo site name (the same unless two model instances
            share a frame name; then ``"<instance>/<frame>"``).
    """

    xml: str
    joint_names: list
    position_indices: np.ndarray
    site_names: dict

    def to_mujoco(self, q_drake: np.ndarray) -> np.ndarray:
        """Returns MuJoCo's qpos for the plant positions ``q_drake`` (rad or m), shape (n,)."""
        return np.asarray(q_drake, dtype=float)[self.position_indices]

    def to_drake(self, q_mujoco: np.ndarray) -> np.ndarray:
        """Returns the plant positions for MuJoCo's qpos ``q_mujoco`` (rad or m), shape (n,)."""
        q = np.empty(len(self.position_indices))
        q[self.position_indices] = q_mujoco
        return q


def ExportMjcf(plant, *, model_name: str = "vf_drake") -> MjcfModel:
    """Returns an :class:`MjcfModel` of a finalized plant's kinematic tree.

    Args:
        plant: A finalized MultibodyPlant whose joints are revolute, prismatic or weld.
        model_name: The MJCF ``<mujoco model=...>`` name.

    Raises:
        ModelError: The plant is not finalized or has another joint type.
    """
    if not plant.is_finalized():
        raise ModelError("ExportMjcf needs a finalized MultibodyPlant")
    inboard = {}
    children = {}
    for i in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(i))
        if joint.type_name() not in _JOINT_TYPES:
            raise ModelError(
                f"joint '{joint.name()}' is a {joint.type_name()} joint; the MJCF export "
                "handles revolute, prismatic and weld joints"
            )
        inboard[joint.child_body().index()] = joint
        children.setdefault(joint.parent_body().index(), []).append(joint.child_body().index())
    joint_frames = set()
    for joint in inboard.values():
        joint_frames.add(joint.frame_on_parent().index())
        joint_frames.add(joint.frame_on_child().index())
    sites = _sites(plant, joint_frames)

    writer = _Writer(plant, inboard, children, sites)
    world = plant.world_body().index()
    for child in children.get(world, []):
        writer.body(child, depth=2)
    indices = np.array([plant.get_joint(j).position_start() for j in writer.joints], dtype=int)
    names = [plant.get_joint(j).name() for j in writer.joints]
    xml = "\n".join(
        [
            f"<mujoco model={quoteattr(model_name)}>",
            '  <compiler angle="radian" autolimits="false"/>',
            "  <worldbody>",
            *writer.lines,
            "  </worldbody>",
            "</mujoco>",
            "",
        ]
    )
    site_names = {plant.get_frame(f).name(): name for f, (_, name) in sites.items()}
    return MjcfModel(xml, names, indices, site_names)


class _Writer:
    """Emits nested ``<body>`` elements depth-first, recording the joints in qpos order."""

    def __init__(self, plant, inboard, children, sites):
        self.plant = plant
        self.inboard = inboard
        self.children = children
        self.sites_by_body = {}
        for frame_index, (body_index, name) in sites.items():
            self.sites_by_body.setdefault(body_index, []).append((frame_index, name))
        self.lines = []
        self.joints = []
        self.body_names = _unique_names(
            plant, [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())]
        )

    def body(self, index: BodyIndex, depth: int) -> None:
        plant = self.plant
        joint = self.inboard[index]
        body = plant.get_body(index)
        pad = "  " * depth
        # Child pose in its parent at q = 0: X_PC = X_PF · X_FM · X_MC, where X_FM is the
        # identity for revolute and prismatic joints at q = 0 and the weld's own fixed pose.
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame()
        X_FM = joint.X_FM() if joint.type_name() == "weld" else RigidTransform()
        X_PC = X_PF @ X_FM @ X_CM.inverse()
        self.lines.append(
            f"{pad}<body name={quoteattr(self.body_names[index])} {_pose_attributes(X_PC)}>"
        )
        inner = pad + "  "
        kind = _JOINT_TYPES[joint.type_name()]
        if kind is not None:
            axis_F = joint.revolute_axis() if kind == "hinge" else joint.translation_axis()
            axis_C = X_CM.rotation() @ axis_F  # frames F and M coincide at q = 0
            lo = float(joint.position_lower_limits()[0])
            hi = float(joint.position_upper_limits()[0])
            limits = (
                f' limited="true" range="{_num(lo)} {_num(hi)}"'
                if np.isfinite(lo) and np.isfinite(hi)
                else ' limited="false"'
            )
            self.lines.append(
                f'{inner}<joint name={quoteattr(joint.name())} type="{kind}" '
                f'pos="{_vec(X_CM.translation())}" axis="{_vec(axis_C)}"{limits}/>'
            )
            self.joints.append(joint.index())
        self.lines.extend(_inertial(body, inner))
        for frame_index, name in self.sites_by_body.get(index, []):
            X_BF = plant.get_frame(frame_index).GetFixedPoseInBodyFrame()
            self.lines.append(f"{inner}<site name={quoteattr(name)} {_pose_attributes(X_BF)}/>")
        for child in self.children.get(index, []):
            self.body(child, depth + 1)
        self.lines.append(f"{pad}</body>")


def _sites(plant, joint_frames) -> dict:
    """The plant's named, non-body, non-joint frames: frame index → (body index, site name)."""
    frames = []
    for i in range(plant.num_frames()):
        frame = plant.get_frame(FrameIndex(i))
        if frame.is_body_frame() or frame.index() in joint_frames:
            continue
        name = frame.name()
        if not name or name.startswith("__") or frame.body().index() == 0:
            continue  # the SDFormat model frame, and weld frames on the world
        frames.append(frame)
    names = _unique_names(plant, frames)
    return {f.index(): (f.body().index(), names[f.index()]) for f in frames}


def _unique_names(plant, elements) -> dict:
    """Element index → its name, or ``"<instance>/<name>"`` where two instances share it."""
    counts = {}
    for e in elements:
        counts[e.name()] = counts.get(e.name(), 0) + 1
    return {
        e.index(): e.name()
        if counts[e.name()] == 1
        else f"{plant.GetModelInstanceName(e.model_instance())}/{e.name()}"
        for e in elements
    }


def _inertial(body, pad: str) -> list:
    """The body's ``<inertial>`` (mass, COM and inertia about the COM in the body frame)."""
    M_BBo_B = body.default_spatial_inertia()
    mass = M_BBo_B.get_mass()
    if not (np.isfinite(mass) and mass > 0):
        return []
    p_BoBcm_B = M_BBo_B.get_com()
    I_BBcm_B = M_BBo_B.Shift(p_BoBcm_B).CalcRotationalInertia().CopyToFullMatrix3()
    full = [I_BBcm_B[i, j] for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))]
    return [
        f'{pad}<inertial pos="{_vec(p_BoBcm_B)}" mass="{_num(mass)}" fullinertia="{_vec(full)}"/>'
    ]


def _pose_attributes(X: RigidTransform) -> str:
    """MJCF ``pos`` and ``quat`` (w x y z) attributes of a pose, at full float precision."""
    quaternion = X.rotation().ToQuaternion()
    wxyz = [quaternion.w(), quaternion.x(), quaternion.y(), quaternion.z()]
    return f'pos="{_vec(X.translation())}" quat="{_vec(wxyz)}"'


def _vec(values) -> str:
    return " ".join(_num(v) for v in values)


def _num(value) -> str:
    return repr(float(value))
