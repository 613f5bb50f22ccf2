"""Writes the sinus-passage phantom: a narrow, gently curved, nasal-passage-like tube.

The passage, its collision pieces and the path through it are computed here rather than typed
into files. Run from anywhere::

    python models/phantoms/make_sinus_phantom.py [output_folder]

It writes, into ``output_folder`` (default: next to this script):

* ``sinus_passage.sdf`` — the model ``sinus_passage``, one link ``sinus_passage``;
* ``sinus_passage/visual.obj`` — the passage wall and the face around the nostril, one mesh
  (illustration only);
* ``sinus_passage/wall_SS_KK.obj`` — the wall as convex pieces, segment SS × sector KK;
* ``sinus_passage/face_KK.obj`` — the face (a flat ring around the nostril), sector KK.

Why convex pieces: Drake's signed-distance queries treat a ``Mesh`` as its convex hull, so a
hollow tube drawn as one mesh would have no inside. Each piece here is the convex hull of
eight vertices (``<drake:declare_convex/>``), and neighbouring pieces share their vertices, so
the pieces tile the wall without gaps and the passage's inner surface is exactly the polygonal
tube the visual shows.

Geometry (link frame ``sinus_passage``; SI units, m):

* the **centreline** c(s), s = arc length from the nostril: it starts at the nostril, pointing
  down (−z), bends toward +x in a circular arc of radius ``BEND_RADIUS`` (mild: a straight
  shaft pivoting in the nostril reaches all of the path) and drifts sideways by
  ``LATERAL_DRIFT`` in y over ``PASSAGE_LENGTH``;
* the **cross-section**: a regular ``SECTORS``-gon inscribed in a circle of radius r(s) — wide
  at the nostril, narrowing to a pinch (the turbinates) and widening again
  (``RADIUS_PROFILE``, smoothly interpolated) — with walls ``WALL_THICKNESS`` thick;
  stations every ``STATION_SPACING`` along s, each in the plane ⊥ the centreline, with the
  polygon carried along by a rotation-minimising frame (so the pieces do not twist);
* the **face**: a ring ``FACE_THICKNESS`` thick around the nostril out to ``FACE_RADIUS``,
  its top face flush with the nostril.

The link frame's origin is on the nostril's axis at the height of the phantom's lowest point
(the centre of its bottom, z up), as for the other phantoms.

Frames (z = the centreline's tangent, into the passage; x = the rotation-minimising normal):

* ``nostril`` — the centre of the passage's entrance, on the face's top surface (z up here,
  out of the passage, like the other phantoms' surface frames);
* ``path_00`` … ``path_NN`` — ``PATH_SAMPLES`` points on the centreline, evenly spaced in arc
  length from ``PATH_START`` to ``PATH_END``: the path the tool tip follows (a b-spline
  through them).
"""

import math
import sys
from pathlib import Path

import numpy as np

#: Length of the passage along its centreline, from the nostril (m).
PASSAGE_LENGTH = 0.072
#: Radius of the centreline's bend in the x–z plane (m).
BEND_RADIUS = 0.20
#: Sideways (y) drift of the centreline's end (m).
LATERAL_DRIFT = 0.003
#: Inner radius r(s) of the passage at arc lengths s (m, m): the circle the polygon is inscribed
#: in. Wide at the nostril, a pinch (turbinates) at 30 mm, wider toward the sinus.
RADIUS_PROFILE = (
    (0.000, 0.0070),
    (0.012, 0.0056),
    (0.030, 0.0050),
    (0.048, 0.0054),
    (0.072, 0.0058),
)
#: Sides of the polygonal cross-section.
SECTORS = 12
#: Spacing of the stations along the centreline (m).
STATION_SPACING = 0.012
#: Wall thickness (m).
WALL_THICKNESS = 0.0015
#: Thickness (m) and outer radius (m) of the face ring around the nostril.
FACE_THICKNESS = 0.005
FACE_RADIUS = 0.025
#: The path: arc lengths of its first and last samples along the centreline (m), and how many.
PATH_START = 0.004
PATH_END = 0.064
PATH_SAMPLES = 16
#: Density of the phantom's material (kg/m³), for its (nominal) inertia.
DENSITY = 1100.0

VISUAL_RGBA = "0.93 0.62 0.58 0.35"
FOLDER = "sinus_passage"
#: Dense samples per metre used to integrate the centreline's arc length.
_DENSE = 20000


def fmt(*values: float) -> str:
    """Formats numbers for SDF: 9 significant digits; no negative zeros."""
    return " ".join(f"{v:.9g}" if abs(v) > 1e-15 else "0" for v in values)


def _raw_centreline(t: np.ndarray) -> np.ndarray:
    """The centreline before re-parameterisation, nostril at the origin, shape (k, 3)."""
    angle = t / BEND_RADIUS
    x = BEND_RADIUS * (1.0 - np.cos(angle))
    y = LATERAL_DRIFT * 0.5 * (1.0 - np.cos(math.pi * t / PASSAGE_LENGTH))
    z = -BEND_RADIUS * np.sin(angle)
    return np.column_stack((x, y, z))


class Centreline:
    """The passage's centreline, by arc length s from the nostril (nostril at the origin).

    Built from dense samples of the raw curve re-parameterised by their arc length; points
    between samples are interpolated linearly (samples 50 µm apart).
    """

    def __init__(self):
        # The raw parameter overshoots so that arc length PASSAGE_LENGTH is inside it.
        t = np.linspace(0.0, 1.05 * PASSAGE_LENGTH, int(_DENSE * 1.05 * PASSAGE_LENGTH) + 1)
        p = _raw_centreline(t)
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
        self._arc, self._p = arc, p

    def points(self, s) -> np.ndarray:
        """c(s) (m), shape (k, 3)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return np.column_stack([np.interp(s, self._arc, self._p[:, i]) for i in range(3)])

    def tangents(self, s, ds: float = 1e-5) -> np.ndarray:
        """Unit tangents at s, shape (k, 3) (central differences)."""
        d = self.points(np.asarray(s) + ds) - self.points(np.asarray(s) - ds)
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def radius(s) -> np.ndarray:
    """r(s): the passage's inner radius (m), cosine-interpolated between the profile's knots."""
    knots = np.array(RADIUS_PROFILE)
    s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), knots[0, 0], knots[-1, 0])
    i = np.clip(np.searchsorted(knots[:, 0], s, side="right") - 1, 0, len(knots) - 2)
    s0, s1 = knots[i, 0], knots[i + 1, 0]
    r0, r1 = knots[i, 1], knots[i + 1, 1]
    w = 0.5 * (1.0 - np.cos(math.pi * (s - s0) / (s1 - s0)))  # C¹ at the knots
    return r0 + (r1 - r0) * w


def rotation_minimising_frames(tangents: np.ndarray) -> np.ndarray:
    """Frames [u, v, t] (columns) along a curve, by parallel transport of the normal.

    From one station to the next, u turns by the smallest rotation that takes the previous
    tangent to the next one (about their cross product), so the frame does not twist about the
    curve.

    Args:
        tangents: Unit tangents at the stations, in order, shape (k, 3).

    Returns:
        Rotation matrices, shape (k, 3, 3): column 2 is the tangent, column 0 the normal u
        (it starts as +x, made ⊥ the first tangent), column 1 is t × u.
    """
    frames = np.empty((len(tangents), 3, 3))
    u = np.array([1.0, 0.0, 0.0]) - tangents[0] * tangents[0][0]
    u /= np.linalg.norm(u)
    for i, t in enumerate(tangents):
        if i > 0:
            axis = np.cross(tangents[i - 1], t)
            sine = float(np.linalg.norm(axis))
            if sine > 1e-15:
                axis /= sine
                cosine = float(tangents[i - 1] @ t)
                # Rodrigues' formula.
                u = u * cosine + np.cross(axis, u) * sine + axis * float(axis @ u) * (1 - cosine)
            u = u - t * float(t @ u)
            u /= np.linalg.norm(u)
        frames[i] = np.column_stack((u, np.cross(t, u), t))
    return frames


def station_arcs() -> np.ndarray:
    """Arc lengths of the stations (m), evenly spaced from 0 to PASSAGE_LENGTH."""
    count = math.ceil(PASSAGE_LENGTH / STATION_SPACING - 1e-9)
    return np.linspace(0.0, PASSAGE_LENGTH, count + 1)


def polygon_angles() -> np.ndarray:
    """The polygon's vertex angles about the centreline (rad), shape (SECTORS,)."""
    return (np.arange(SECTORS) + 0.5) * (2.0 * math.pi / SECTORS)


class Passage:
    """The passage's geometry in the link frame (m): stations, rings of vertices, frames.

    Attributes:
        centreline: The :class:`Centreline` (nostril at the origin).
        offset: Added to every point to go to the link frame (m), shape (3,).
        arcs: Station arc lengths (m), shape (M,).
        frames: Rotation-minimising frames at the stations, shape (M, 3, 3).
        inner, outer: Ring vertices in the link frame, shape (M, SECTORS, 3).
        face_inner, face_outer: The face ring's vertices, [top, bottom] × sector, shape
            (2, SECTORS, 3).
    """

    def __init__(self):
        self.centreline = Centreline()
        self.arcs = station_arcs()
        centres = self.centreline.points(self.arcs)
        self.frames = rotation_minimising_frames(self.centreline.tangents(self.arcs))
        angles = polygon_angles()
        ring = np.column_stack((np.cos(angles), np.sin(angles), np.zeros(SECTORS)))
        # Ring directions in world: u cos θ + v sin θ at each station, shape (M, SECTORS, 3).
        directions = np.einsum("mij,kj->mki", self.frames, ring)
        r = radius(self.arcs)[:, None, None]
        inner = centres[:, None, :] + r * directions
        outer = centres[:, None, :] + (r + WALL_THICKNESS) * directions
        # The face around the nostril: the entrance polygon, flat, from the top down.
        top_ring = radius(0.0)[0] * ring
        face_ring = (FACE_RADIUS / math.cos(math.pi / SECTORS)) * ring
        down = np.array([0.0, 0.0, -FACE_THICKNESS])
        face_inner = np.array([top_ring, top_ring + down])
        face_outer = np.array([face_ring, face_ring + down])
        lowest = min(inner[..., 2].min(), outer[..., 2].min(), face_outer[..., 2].min())
        self.offset = np.array([0.0, 0.0, -lowest])
        self.inner = inner + self.offset
        self.outer = outer + self.offset
        self.face_inner = face_inner + self.offset
        self.face_outer = face_outer + self.offset

    def nostril_W(self) -> np.ndarray:
        """The nostril (centre of the entrance) in the link frame (m), shape (3,)."""
        return self.offset.copy()

    def path_arcs(self) -> np.ndarray:
        """Arc lengths of the path samples (m), shape (PATH_SAMPLES,)."""
        return np.linspace(PATH_START, PATH_END, PATH_SAMPLES)

    def path_points(self) -> np.ndarray:
        """The path samples in the link frame (m), shape (PATH_SAMPLES, 3)."""
        return self.centreline.points(self.path_arcs()) + self.offset

    def path_frames(self) -> np.ndarray:
        """The path samples' frames (z = tangent), shape (PATH_SAMPLES, 3, 3)."""
        # Carried from the nostril on a fine grid, so that x is the same untwisted normal.
        dense = np.linspace(0.0, PATH_END, 1201)
        frames = rotation_minimising_frames(self.centreline.tangents(dense))
        index = np.rint(self.path_arcs() / PATH_END * (len(dense) - 1)).astype(int)
        return frames[index]

    def wall_pieces(self):
        """Yields (name, vertices (8, 3)) of each convex wall piece."""
        for i in range(len(self.arcs) - 1):
            for k in range(SECTORS):
                j = (k + 1) % SECTORS
                vertices = np.array(
                    [
                        self.inner[i, k],
                        self.inner[i, j],
                        self.outer[i, j],
                        self.outer[i, k],
                        self.inner[i + 1, k],
                        self.inner[i + 1, j],
                        self.outer[i + 1, j],
                        self.outer[i + 1, k],
                    ]
                )
                yield f"wall_{i:02d}_{k:02d}", vertices

    def face_pieces(self):
        """Yields (name, vertices (8, 3)) of each convex piece of the face ring."""
        for k in range(SECTORS):
            j = (k + 1) % SECTORS
            top = [self.face_inner[0, k], self.face_inner[0, j]]
            top += [self.face_outer[0, j], self.face_outer[0, k]]
            bottom = [self.face_inner[1, k], self.face_inner[1, j]]
            bottom += [self.face_outer[1, j], self.face_outer[1, k]]
            yield f"face_{k:02d}", np.array(top + bottom)


#: The six quads of a hexahedron whose vertices are two rings of four (0–3 and 4–7).
_HEX_QUADS = ((0, 1, 2, 3), (4, 7, 6, 5), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0))


def hexahedron_triangles(vertices: np.ndarray) -> list[tuple[int, int, int]]:
    """The 12 triangles of a convex hexahedron, wound counter-clockwise seen from outside."""
    centre = vertices.mean(axis=0)
    triangles = []
    for a, b, c, d in _HEX_QUADS:
        for tri in ((a, b, c), (a, c, d)):
            p = vertices[list(tri)]
            normal = np.cross(p[1] - p[0], p[2] - p[0])
            if float(normal @ (p.mean(axis=0) - centre)) < 0:
                tri = (tri[0], tri[2], tri[1])
            triangles.append(tri)
    return triangles


def obj_text(vertices: np.ndarray, triangles, comment: str) -> str:
    """Wavefront OBJ text of one mesh (vertices in m; faces 1-based)."""
    lines = [f"# {comment}", "# GENERATED by make_sinus_phantom.py; units: m"]
    lines += [f"v {fmt(*v)}" for v in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles]
    return "\n".join(lines) + "\n"


def visual_mesh(passage: Passage) -> tuple[np.ndarray, list]:
    """One mesh of the wall's inner and outer surfaces, its far rim and the face ring."""
    vertices, triangles = [], []

    def add_quad_strip(a: np.ndarray, b: np.ndarray, flip: bool) -> None:
        # a, b: two rings of SECTORS vertices; quads between them, closed around.
        start = len(vertices)
        vertices.extend(a)
        vertices.extend(b)
        for k in range(SECTORS):
            j = (k + 1) % SECTORS
            p, q, r, s = start + k, start + j, start + SECTORS + j, start + SECTORS + k
            triangles.extend([(p, r, q), (p, s, r)] if flip else [(p, q, r), (p, r, s)])

    for i in range(len(passage.arcs) - 1):
        add_quad_strip(passage.inner[i], passage.inner[i + 1], flip=False)
        add_quad_strip(passage.outer[i], passage.outer[i + 1], flip=True)
    add_quad_strip(passage.inner[-1], passage.outer[-1], flip=True)
    add_quad_strip(passage.face_inner[0], passage.face_outer[0], flip=True)
    add_quad_strip(passage.face_inner[1], passage.face_outer[1], flip=False)
    add_quad_strip(passage.face_outer[0], passage.face_outer[1], flip=False)
    return np.array(vertices), triangles


def hull_volume_and_centroid(vertices: np.ndarray) -> tuple[float, np.ndarray]:
    """Volume (m³) and centroid (m) of a convex hexahedron, by tetrahedra from its centre."""
    centre = vertices.mean(axis=0)
    volume, moment = 0.0, np.zeros(3)
    for a, b, c in hexahedron_triangles(vertices):
        p = [vertices[a], vertices[b], vertices[c]]
        v = float(np.dot(p[0] - centre, np.cross(p[1] - centre, p[2] - centre))) / 6.0
        volume += v
        moment += v * (centre + p[0] + p[1] + p[2]) / 4.0
    return volume, moment / volume


def inertial_xml(pieces) -> str:
    """The link's inertial element: each convex piece lumped at its centroid (nominal only —
    the phantom is welded)."""
    masses, centres = [], []
    for _, vertices in pieces:
        volume, centroid = hull_volume_and_centroid(vertices)
        masses.append(DENSITY * volume)
        centres.append(centroid)
    m = np.array(masses)
    c = np.array(centres)
    mass = float(m.sum())
    com = (m[:, None] * c).sum(axis=0) / mass
    r = c - com
    inertia = np.einsum("k,kij->ij", m, np.einsum("ki,ki->k", r, r)[:, None, None] * np.eye(3))
    inertia -= np.einsum("k,ki,kj->ij", m, r, r)
    inertia += 1e-9 * np.eye(3)  # the lumped pieces' own (tiny) inertia, keeps it positive
    moments = {
        f"i{a}{b}": f"{inertia[i, j]:.6g}"
        for i, a in enumerate("xyz")
        for j, b in enumerate("xyz")
    }
    return f"""      <inertial>
        <pose>{fmt(*com, 0, 0, 0)}</pose>
        <mass>{mass:.6g}</mass>
        <inertia>
          <ixx>{moments["ixx"]}</ixx><ixy>{moments["ixy"]}</ixy><ixz>{moments["ixz"]}</ixz>
          <iyy>{moments["iyy"]}</iyy><iyz>{moments["iyz"]}</iyz><izz>{moments["izz"]}</izz>
        </inertia>
      </inertial>
"""


def rpy(R: np.ndarray) -> tuple[float, float, float]:
    """SDF roll, pitch, yaw (rad) of a rotation matrix (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def frame_xml(name: str, p: np.ndarray, R: np.ndarray, comment: str) -> str:
    """A frame attached to the link, at p with orientation R (in the link frame)."""
    return f"""    <!-- {comment} -->
    <frame name="{name}" attached_to="sinus_passage">
      <pose relative_to="sinus_passage">{fmt(*p, *rpy(R))}</pose>
    </frame>
"""


def collision_xml(name: str) -> str:
    return f"""      <collision name="{name}">
        <geometry><mesh><uri>{FOLDER}/{name}.obj</uri><drake:declare_convex/></mesh></geometry>
      </collision>
"""


def make_files() -> dict[str, str]:
    """Returns every file the phantom consists of: relative path → text."""
    passage = Passage()
    walls = list(passage.wall_pieces())
    faces = list(passage.face_pieces())
    files = {}
    for name, vertices in walls + faces:
        files[f"{FOLDER}/{name}.obj"] = obj_text(
            vertices, hexahedron_triangles(vertices), f"sinus_passage convex piece {name}"
        )
    vertices, triangles = visual_mesh(passage)
    files[f"{FOLDER}/visual.obj"] = obj_text(vertices, triangles, "sinus_passage visual mesh")
    collisions = "".join(collision_xml(name) for name, _ in walls + faces)
    nostril = passage.nostril_W()
    frames = frame_xml(
        "nostril", nostril, np.eye(3), "Centre of the passage's entrance; z up (out of it)."
    )
    for i, (p, R) in enumerate(zip(passage.path_points(), passage.path_frames(), strict=True)):
        frames += frame_xml(
            f"path_{i:02d}",
            p,
            R,
            f"Path sample {i}: s = {passage.path_arcs()[i] * 1e3:.1f} mm; z = tangent, inward.",
        )
    low, high = radius(0.0)[0], min(r for _, r in RADIUS_PROFILE)
    mm = {
        "length": f"{PASSAGE_LENGTH * 1e3:g}",
        "bend": f"{BEND_RADIUS * 1e3:g}",
        "drift": f"{LATERAL_DRIFT * 1e3:g}",
        "low": f"{low * 1e3:g}",
        "high": f"{high * 1e3:g}",
        "wall": f"{WALL_THICKNESS * 1e3:g}",
        "face": f"{FACE_THICKNESS * 1e3:g}",
        "face_r": f"{FACE_RADIUS * 1e3:g}",
        "start": f"{PATH_START * 1e3:g}",
        "end": f"{PATH_END * 1e3:g}",
        "last": f"{PATH_SAMPLES - 1:02d}",
    }
    files["sinus_passage.sdf"] = f"""<?xml version="1.0"?>
<!--
  sinus_passage: a narrow, gently curved, nasal-passage-like tube with a face ring around its
  entrance (the nostril).
  GENERATED by make_sinus_phantom.py (do not edit by hand; edit the script and rerun it).

  Centreline: {mm["length"]} mm long from the nostril, down (-z), bending toward +x with radius
  {mm["bend"]} mm and drifting {mm["drift"]} mm in y. Cross-section: a {SECTORS}-gon inscribed in
  a circle of radius {mm["low"]} mm at the nostril, {mm["high"]} mm at the pinch; wall
  {mm["wall"]} mm thick. Face ring {mm["face"]} mm thick, out to {mm["face_r"]} mm.
  Collision: {len(walls)} convex wall pieces and {len(faces)} face pieces (sinus_passage/*.obj,
  each declared convex: Drake's signed distance treats a mesh as its convex hull, so the
  hollow tube is tiled by convex pieces). Visual: sinus_passage/visual.obj.
  Frames: nostril (entrance centre, z up); path_00 .. path_{mm["last"]}: the path the tool tip
  follows, on the centreline from s = {mm["start"]} mm to {mm["end"]} mm (z = tangent, inward).
  One (non-static) link named like the model; its frame is on the nostril's axis at the
  height of the phantom's lowest point, z up. The scenario welds it where the phantom sits.
  Units: SI (m, kg).
-->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="sinus_passage">
    <link name="sinus_passage">
{inertial_xml(walls + faces)}      <visual name="passage_visual">
        <geometry><mesh><uri>{FOLDER}/visual.obj</uri></mesh></geometry>
        <material><diffuse>{VISUAL_RGBA}</diffuse></material>
      </visual>
{collisions}    </link>
{frames}  </model>
</sdf>
"""
    return files


def main(argv: list[str]) -> None:
    """Writes the files into argv[1], or next to this script."""
    out = Path(argv[1]) if len(argv) > 1 else Path(__file__).parent
    (out / FOLDER).mkdir(parents=True, exist_ok=True)
    for old in (out / FOLDER).glob("*.obj"):
        old.unlink()
    files = make_files()
    for relative, text in files.items():
        (out / relative).write_text(text)
    print(f"wrote {len(files)} files under {out}")


if __name__ == "__main__":
    main(sys.argv)
