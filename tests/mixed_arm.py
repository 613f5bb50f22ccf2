"""A small 7-joint arm with revolute and prismatic joints, built in code for the core tests."""

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

# (joint type, axis in the parent link frame, offset of the child link from the parent (m))
_CHAIN = [
    ("revolute", "0 0 1", "0 0 0.10"),
    ("prismatic", "0 0 1", "0 0 0.20"),
    ("revolute", "0 1 0", "0.05 0 0.15"),
    ("revolute", "1 0 0", "0 0.04 0.12"),
    ("prismatic", "1 0 0", "0.10 0 0"),
    ("revolute", "0 0 1", "0 0 -0.05"),
    ("revolute", "0 1 0", "0 0 -0.08"),
]

LOWER = np.array([-2.9, -0.1, -2.0, -2.0, -0.1, -2.9, -2.0])
UPPER = np.array([2.9, 0.3, 2.0, 2.0, 0.2, 2.9, 2.0])
RATE = np.array([1.5, 0.1, 1.5, 1.5, 0.1, 2.0, 2.0])
#: A configuration away from singularities and limits.
Q0 = np.array([0.3, 0.05, 0.4, -0.3, 0.05, 0.2, 0.5])


def _link(name: str, pose: str = "") -> str:
    return f"""
    <link name="{name}">{pose}
      <inertial><mass>0.5</mass>
        <inertia><ixx>1e-3</ixx><iyy>1e-3</iyy><izz>1e-3</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
    </link>"""


def mixed_arm_sdf() -> str:
    """Returns the SDFormat text of the arm; the last link carries a frame 'tool' (z = axis)."""
    parts = ['<sdf version="1.9"><model name="mixed_arm">', _link("link0")]
    for i, (kind, axis, offset) in enumerate(_CHAIN, start=1):
        pose = f"<pose relative_to='link{i - 1}'>{offset} 0 0 0</pose>"
        parts.append(_link(f"link{i}", pose))
        parts.append(
            f"""<joint name="j{i}" type="{kind}"><parent>link{i - 1}</parent>
            <child>link{i}</child><axis><xyz>{axis}</xyz>
            <limit><lower>{LOWER[i - 1]}</lower><upper>{UPPER[i - 1]}</upper>
            <velocity>{RATE[i - 1]}</velocity><effort>100</effort></limit></axis></joint>"""
        )
    parts.append(
        '<frame name="tool" attached_to="link7"><pose>0.02 0 -0.12 3.14159265358979 0 0</pose>'
        "</frame>"
    )
    parts.append(
        '<joint name="weld" type="fixed"><parent>world</parent><child>link0</child></joint>'
    )
    parts.append("</model></sdf>")
    return "\n".join(parts)


def make_mixed_arm() -> MultibodyPlant:
    """Returns the finalized continuous plant of the arm (5 revolute and 2 prismatic joints)."""
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(mixed_arm_sdf(), "sdf")
    plant.Finalize()
    return plant


def make_two_mixed_arms() -> MultibodyPlant:
    """Two mixed arms, models ``left`` and ``right``, in one finalized continuous plant; each
    file welds its arm to the world, so the two overlap and every frame name is in both."""
    plant = MultibodyPlant(0.0)
    for name in ("left", "right"):
        (instance,) = Parser(plant, name).AddModelsFromString(mixed_arm_sdf(), "sdf")
        plant.RenameModelInstance(instance, name)
    plant.Finalize()
    return plant
