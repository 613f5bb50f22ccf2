"""A small arm in URDF, as a user brings one: three joints and a flange."""


def ThreeJointUrdf(transmissions=(), *, base="base", flange="flange") -> str:
    """A 3-joint arm (revolute, prismatic, revolute) in URDF, with a ``<transmission>`` for
    each joint of ``transmissions``, in that order; its root link is ``base`` and the frame a
    tool goes on ``flange``."""
    inertial = (
        '<inertial><mass value="0.5"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0"'
        ' ixz="0" iyz="0"/></inertial>'
    )
    chain = [
        ("j1", "revolute", "0 0 1"),
        ("j2", "prismatic", "1 0 0"),
        ("j3", "revolute", "0 1 0"),
    ]
    parts = ['<robot name="users_arm">', f'<link name="{base}">{inertial}</link>']
    for i, (name, kind, axis) in enumerate(chain, start=1):
        parent = base if i == 1 else f"l{i - 1}"
        parts.append(f'<link name="l{i}">{inertial}</link>')
        parts.append(
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 0.1"/><axis xyz="{axis}"/>'
            '<limit lower="-0.5" upper="0.5" velocity="0.5" effort="50"/></joint>'
        )
    parts.append(
        '<joint name="flange_weld" type="fixed"><parent link="l3"/>'
        f'<child link="{flange}"/><origin xyz="0 0 0.1"/></joint><link name="{flange}"/>'
    )
    parts += [
        f'<transmission name="t_{joint}"><type>transmission_interface/SimpleTransmission</type>'
        f'<joint name="{joint}"/><actuator name="motor_{joint}"/></transmission>'
        for joint in transmissions
    ]
    return "\n".join([*parts, "</robot>"])
