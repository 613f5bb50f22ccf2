"""Writes ``needle_holder.sdf``: a needle holder gripping a 3/8-circle suture needle.

The needle arc is computed here rather than typed into the SDF. Run from anywhere::

    python models/tools/make_needle_holder.py [output.sdf]

Geometry (all in the ``needle_holder`` link frame, which is the mounting point welded to the
robot's ``tool_flange``; +z is the tool axis, handle -> tip; SI units, m and kg):

* handle: cylinder r = 8 mm, z in [0, 0.07];
* shaft: cylinder r = 2.5 mm, z in [0.07, SHAFT_END_Z];
* needle: a 3/8 circle of arc length 30 mm, radius r = 0.030 / (0.75 π), wire radius 0.5 mm,
  in the plane z = NEEDLE_CENTER_Z, centred on the tool axis, running from the swage end at
  angle -135° to the tip at angle 0° (angles about +z from +x), drawn as N_SEGMENTS capsules
  whose end spheres are centred on the arc (the last one is shortened so that its rounded
  end is exactly at the tip);
* jaw: a short arm (capsule) from the shaft end to the swage end, which it grips.

Frames: ``needle_center`` (on the axis at the needle centre, z = needle-plane normal = tool
axis), ``needle_plane_normal`` (same pose), ``needle_tip`` (at (r, 0, 0) in needle_center,
x radial outward, z the tangent along the direction of travel for a positive rotation about
needle_center's z, i.e. +y of needle_center).
"""

import math
import sys
from pathlib import Path

#: Needle arc length (m) and the fraction of a full circle it spans (3/8).
NEEDLE_ARC_LENGTH = 0.030
NEEDLE_CIRCLE_FRACTION = 0.375
#: Needle radius r (m): arc length / swept angle = 0.030 / (0.75 π) ≈ 0.0127324.
NEEDLE_RADIUS = NEEDLE_ARC_LENGTH / (2.0 * math.pi * NEEDLE_CIRCLE_FRACTION)
#: Radius of the needle wire (m).
NEEDLE_WIRE_RADIUS = 0.0005
#: Angles (rad) of the swage end and of the tip about the needle centre's z, from its x.
SWAGE_ANGLE = -2.0 * math.pi * NEEDLE_CIRCLE_FRACTION
TIP_ANGLE = 0.0
#: Number of capsules the needle arc is drawn with.
N_SEGMENTS = 16
#: Height of the needle centre (and needle plane) along the tool axis (m).
NEEDLE_CENTER_Z = 0.16
#: Handle (m), shaft (m) and their masses (kg); the needle and jaw are too light to count.
HANDLE_RADIUS, HANDLE_LENGTH, HANDLE_MASS = 0.008, 0.07, 0.045
SHAFT_RADIUS, SHAFT_END_Z, SHAFT_MASS = 0.0025, 0.157, 0.010
JAW_RADIUS = 0.0012

HANDLE_RGBA = "0.15 0.20 0.30 1"
STEEL_RGBA = "0.80 0.80 0.82 1"
NEEDLE_RGBA = "0.55 0.55 0.60 1"


def fmt(*values: float) -> str:
    """Formats numbers for SDF: the shortest text that reads back exactly; no negative zeros."""
    return " ".join(repr(float(v)) if abs(v) > 1e-15 else "0" for v in values)


def arc_point(angle: float) -> tuple[float, float, float]:
    """Returns the point of the needle arc at ``angle`` (rad), in the link frame (m)."""
    return (
        NEEDLE_RADIUS * math.cos(angle),
        NEEDLE_RADIUS * math.sin(angle),
        NEEDLE_CENTER_Z,
    )


def capsule_between(a, b) -> tuple[str, float]:
    """Returns (pose, length) of a capsule whose end spheres are centred on points a and b (m).

    The capsule's axis (its local z) points from a to b; ``length`` is its cylinder part.
    """
    d = [bi - ai for ai, bi in zip(a, b, strict=True)]
    length = math.sqrt(sum(di * di for di in d))
    mid = [(ai + bi) / 2 for ai, bi in zip(a, b, strict=True)]
    # z -> d: tilt by pitch about y, then turn by yaw about z (SDF rpy = Rz(yaw) Ry(pitch)).
    pitch = math.acos(max(-1.0, min(1.0, d[2] / length)))
    yaw = math.atan2(d[1], d[0])
    return fmt(*mid, 0.0, pitch, yaw), length


def geometry_xml(name: str, pose: str, shape: str, rgba: str) -> str:
    """Returns a matching visual and collision element for one primitive ``shape``."""
    return f"""      <visual name="{name}_visual">
        <pose>{pose}</pose>
        <geometry>{shape}</geometry>
        <material><diffuse>{rgba}</diffuse></material>
      </visual>
      <collision name="{name}_collision">
        <pose>{pose}</pose>
        <geometry>{shape}</geometry>
      </collision>
"""


def cylinder(radius: float, length: float) -> str:
    """Returns an SDF cylinder (m), axis along its local z."""
    return f"<cylinder><radius>{fmt(radius)}</radius><length>{fmt(length)}</length></cylinder>"


def capsule(radius: float, length: float) -> str:
    """Returns an SDF capsule (m), axis along its local z."""
    return f"<capsule><radius>{fmt(radius)}</radius><length>{fmt(length)}</length></capsule>"


def inertial_xml() -> str:
    """Returns the link's inertial element: handle and shaft as solid cylinders on the axis."""
    shaft_length = SHAFT_END_Z - HANDLE_LENGTH
    parts = [  # (mass kg, radius m, length m, centre z m)
        (HANDLE_MASS, HANDLE_RADIUS, HANDLE_LENGTH, HANDLE_LENGTH / 2),
        (SHAFT_MASS, SHAFT_RADIUS, shaft_length, HANDLE_LENGTH + shaft_length / 2),
    ]
    mass = sum(m for m, *_ in parts)
    com_z = sum(m * z for m, _, _, z in parts) / mass
    ixx = sum(m * (3 * r * r + h * h) / 12 + m * (z - com_z) ** 2 for m, r, h, z in parts)
    izz = sum(m * r * r / 2 for m, r, _, _ in parts)
    return f"""      <inertial>
        <pose>{fmt(0, 0, com_z, 0, 0, 0)}</pose>
        <mass>{fmt(mass)}</mass>
        <inertia>
          <ixx>{ixx:.6g}</ixx><ixy>0</ixy><ixz>0</ixz>
          <iyy>{ixx:.6g}</iyy><iyz>0</iyz><izz>{izz:.6g}</izz>
        </inertia>
      </inertial>
"""


def needle_xml() -> str:
    """Returns the needle's capsules, from the swage end to the tip."""
    out = ""
    step = (TIP_ANGLE - SWAGE_ANGLE) / N_SEGMENTS
    for i in range(N_SEGMENTS):
        a = arc_point(SWAGE_ANGLE + i * step)
        b = arc_point(SWAGE_ANGLE + (i + 1) * step)
        if i == N_SEGMENTS - 1:  # pull the last end sphere in so its surface is at the tip
            chord = math.dist(a, b)
            b = tuple(
                bi - NEEDLE_WIRE_RADIUS * (bi - ai) / chord for ai, bi in zip(a, b, strict=True)
            )
        pose, length = capsule_between(a, b)
        out += geometry_xml(
            f"needle_{i:02d}", pose, capsule(NEEDLE_WIRE_RADIUS, length), NEEDLE_RGBA
        )
    return out


def make_sdf() -> str:
    """Returns the text of needle_holder.sdf."""
    shaft_length = SHAFT_END_Z - HANDLE_LENGTH
    jaw_pose, jaw_length = capsule_between((0.0, 0.0, SHAFT_END_Z), arc_point(SWAGE_ANGLE))
    handle = geometry_xml(
        "handle",
        fmt(0, 0, HANDLE_LENGTH / 2, 0, 0, 0),
        cylinder(HANDLE_RADIUS, HANDLE_LENGTH),
        HANDLE_RGBA,
    )
    shaft = geometry_xml(
        "shaft",
        fmt(0, 0, HANDLE_LENGTH + shaft_length / 2, 0, 0, 0),
        cylinder(SHAFT_RADIUS, shaft_length),
        STEEL_RGBA,
    )
    jaw = geometry_xml("jaw", jaw_pose, capsule(JAW_RADIUS, jaw_length), STEEL_RGBA)
    body = inertial_xml() + handle + shaft + jaw + needle_xml()
    r = NEEDLE_RADIUS
    return f"""<?xml version="1.0"?>
<!--
  needle_holder: a needle holder gripping a 3/8-circle suture needle.
  GENERATED by make_needle_holder.py (do not edit by hand; edit the script and rerun it).

  One link, `needle_holder`, whose frame is the mounting point: the scenario welds it to the
  robot's `tool_flange` with identity pose; +z is the tool axis (handle -> tip).
  Needle: arc length {fmt(NEEDLE_ARC_LENGTH)} m, radius r = {fmt(r)} m,
  wire radius {fmt(NEEDLE_WIRE_RADIUS)} m, drawn as {N_SEGMENTS} capsules, in the plane
  z = {fmt(NEEDLE_CENTER_Z)} m (perpendicular to the tool axis), centred on the axis, from
  the swage end at {fmt(math.degrees(SWAGE_ANGLE))} deg (gripped by the jaw) to the tip at 0 deg.
  Frames:
    needle_center        needle centre, z = needle-plane normal (= tool axis).
    needle_plane_normal  same pose as needle_center.
    needle_tip           p = (r, 0, 0) in needle_center; x radial outward, z = tip tangent
                         (direction of travel for a positive rotation about needle_center z).
  Units: SI (m, kg).
-->
<sdf version="1.9">
  <model name="needle_holder">
    <link name="needle_holder">
{body}    </link>

    <!-- Needle centre: on the tool axis, z = needle-plane normal (= tool axis). -->
    <frame name="needle_center" attached_to="needle_holder">
      <pose relative_to="needle_holder">{fmt(0, 0, NEEDLE_CENTER_Z, 0, 0, 0)}</pose>
    </frame>
    <!-- The needle plane's normal: the same pose as needle_center, under the name users seek. -->
    <frame name="needle_plane_normal" attached_to="needle_center">
      <pose relative_to="needle_center">0 0 0 0 0 0</pose>
    </frame>
    <!-- Needle tip: x radial outward, z = tangent in the direction of travel (+y of centre). -->
    <frame name="needle_tip" attached_to="needle_center">
      <pose relative_to="needle_center">{fmt(r, 0, 0, -math.pi / 2, 0, 0)}</pose>
    </frame>
  </model>
</sdf>
"""


def main(argv: list[str]) -> None:
    """Writes the SDF to argv[1], or next to this script."""
    out = Path(argv[1]) if len(argv) > 1 else Path(__file__).with_name("needle_holder.sdf")
    out.write_text(make_sdf())
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv)
