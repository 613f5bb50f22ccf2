"""Exact distances from a segment (a capsule's or sphere's core) to convex shapes, batched.

Why this exists. Drake 1.51 computes the signed distance of a capsule to a box or a convex mesh
with FCL's GJK, which stops early: for a long capsule lying nearly parallel to a face at a
fraction of a millimetre — a tool shaft sliding along a wall, the case a clearance fixture
lives in — it over-estimates the distance by tenths of a millimetre (measured for an 87 mm
capsule 0.3–2 mm from a face, against dense ground truth: up to 0.18 mm against a
3 × 1.5 × 6 mm box, 0.5 mm against a convex wall piece; ``notebooks/04_anatomy_constraints``
repeats the measurement on the sinus phantom). A capsule is a segment S swept by a radius r, so
its distance to a convex shape G is d(S, G) − r, and d(S, G) has a closed form for the shapes
below; ``tests/test_capsule_distance.py`` checks it against SceneGraph's exact point queries.
The shapes, poses and sizes still come from SceneGraph.

For a convex polytope P (a box, or a convex mesh's hull) that S does not intersect, the closest
pair has its point on S at an end of S, or its point on P on an edge of P (if it were inside a
face with S's point inside S, S would be parallel to that face and the same distance would be
reached where S's projection leaves the face — at an edge — or at an end of S). An end's
closest point on P is inside a face it projects into from outside, or on an edge. So

    d(S, P) = min( d(a, P), d(b, P), d(S, E) over edges E ),

where d(a, P) is the least of a's distances to the faces it projects into and to the edges.


Everything is vectorised over a batch of K (segment, polytope) pairs of the same padded size
(the numpy calls, not the arithmetic, are the cost). If S intersects P, the result is flagged
(the caller asks SceneGraph for the penetration instead).

Arrays: points (m) in the polytope's frame; K = batch size.
"""

import math
from dataclasses import dataclass, fields

import numpy as np
from pydrake.geometry import Box, Convex, Mesh

from vf_drake.errors import FixtureError

_EPS = 1e-18  # squared length (m²) below which a segment counts as a point

#: Faces meeting at less than this (rad) make no corner (a quad split into two triangles).
SHARP_ANGLE = 1e-3


class Polytope:
    """A convex polytope as oriented triangles and edges, in its geometry frame (m).

    Attributes:
        normals: Outward unit normals of the triangles, (F, 3).
        offsets: c of each face plane nᵀx = c, (F,).
        side_normals: For each triangle's three sides, the in-plane normal pointing into the
            triangle, (F, 3, 3); a point p of the plane is inside iff side_normals·p ≥
            side_offsets for all three.
        side_offsets: (F, 3).
        edge_starts: The first end of each edge, (E, 3).
        edge_vectors: Each edge's second end minus its first, (E, 3).
        edge_lengths2: Their squared lengths (m²), (E,).
        edge_sharp: Whether each edge is a corner of the polytope (its two faces meet at more
            than :data:`SHARP_ANGLE`), not a diagonal of a flat face, (E,).
    """

    def __init__(self, vertices: np.ndarray, faces: list):
        vertices = np.asarray(vertices, dtype=float)
        centre = vertices.mean(axis=0)
        triangles, normals, tri_vertices = [], [], []
        edges = set()
        for face in faces:
            for i in range(1, len(face) - 1):  # fan triangulation of a convex polygon
                tri = [face[0], face[i], face[i + 1]]
                p = vertices[tri]
                n = np.cross(p[1] - p[0], p[2] - p[0])
                length = np.linalg.norm(n)
                if length < 1e-15:
                    continue
                n /= length
                if float(n @ (p[0] - centre)) < 0.0:
                    tri = [tri[0], tri[2], tri[1]]
                    n = -n
                triangles.append(vertices[tri])
                tri_vertices.append(tri)
                normals.append(n)
            for i in range(len(face)):
                a, b = face[i], face[(i + 1) % len(face)]
                edges.add((min(a, b), max(a, b)))
        triangles = np.array(triangles)
        self.normals = np.array(normals)
        self.offsets = np.einsum("ij,ij->i", self.normals, triangles[:, 0])
        sides = np.roll(triangles, -1, axis=1) - triangles  # v_{i+1} − v_i, (F, 3, 3)
        self.side_normals = np.cross(self.normals[:, None, :], sides)
        self.side_offsets = np.einsum("fij,fij->fi", self.side_normals, triangles)
        pairs = sorted(edges)
        self.edge_starts = np.array([vertices[a] for a, _ in pairs])
        self.edge_vectors = np.array([vertices[b] - vertices[a] for a, b in pairs])
        self.edge_lengths2 = np.einsum("ij,ij->i", self.edge_vectors, self.edge_vectors)
        # An edge between two (nearly) coplanar triangles — a quad's diagonal — is no corner.
        faces_of = {edge: [] for edge in pairs}
        for f, tri in enumerate(tri_vertices):
            for i in range(3):
                key = (min(tri[i], tri[(i + 1) % 3]), max(tri[i], tri[(i + 1) % 3]))
                if key in faces_of:
                    faces_of[key].append(f)
        self.edge_sharp = np.array(
            [
                len(faces_of[e]) != 2
                or float(self.normals[faces_of[e][0]] @ self.normals[faces_of[e][1]])
                < math.cos(SHARP_ANGLE)
                for e in pairs
            ]
        )

    @staticmethod
    def FromShape(shape) -> "Polytope":
        """The polytope of a Box, or of a Convex's or Mesh's convex hull (SceneGraph's view)."""
        if isinstance(shape, Box):
            h = np.array([shape.width(), shape.depth(), shape.height()]) / 2.0
            vertices = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
            faces = [
                [0, 1, 3, 2],
                [4, 6, 7, 5],
                [0, 4, 5, 1],
                [2, 3, 7, 6],
                [0, 2, 6, 4],
                [1, 5, 7, 3],
            ]
            return Polytope(vertices, faces)
        if isinstance(shape, (Convex, Mesh)):
            hull = shape.GetConvexHull()
            vertices = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
            faces = []
            for f in range(hull.num_faces()):
                element = hull.element(f)
                faces.append([element.vertex(i) for i in range(element.num_vertices())])
            return Polytope(vertices, faces)
        raise FixtureError(f"{type(shape).__name__} is not a polytope")


@dataclass
class PolytopeBatch:
    """K polytopes padded to the same number of faces F and edges E (the padding repeats each
    one's first face and edge, which changes no minimum). Fields as in :class:`Polytope`, with
    a leading K axis, and two of their products that every query would otherwise recompute:
    ``side_normals_T`` (each face's side normals as columns, (K, F, 3, 3), for one batched
    matrix product) and ``edge_start_dots`` (each edge's start · its vector, (K, E))."""

    normals: np.ndarray
    offsets: np.ndarray
    side_normals: np.ndarray
    side_offsets: np.ndarray
    edge_starts: np.ndarray
    edge_vectors: np.ndarray
    edge_lengths2: np.ndarray
    edge_sharp: np.ndarray
    side_normals_T: np.ndarray
    edge_start_dots: np.ndarray

    @staticmethod
    def Stack(polytopes: list) -> "PolytopeBatch":
        F = max(len(p.normals) for p in polytopes)
        E = max(len(p.edge_starts) for p in polytopes)

        def pad(array, size):
            extra = size - len(array)
            return np.concatenate([array, np.repeat(array[:1], extra, axis=0)]) if extra else array

        def stack(name, size):
            return np.array([pad(getattr(p, name), size) for p in polytopes])

        side_normals = stack("side_normals", F)
        edge_starts = stack("edge_starts", E)
        edge_vectors = stack("edge_vectors", E)
        return PolytopeBatch(
            stack("normals", F),
            stack("offsets", F),
            side_normals,
            stack("side_offsets", F),
            edge_starts,
            edge_vectors,
            stack("edge_lengths2", E),
            stack("edge_sharp", E),
            np.ascontiguousarray(np.swapaxes(side_normals, -1, -2)),
            np.einsum("kei,kei->ke", edge_starts, edge_vectors),
        )

    def Take(self, index) -> "PolytopeBatch":
        """The batch of the polytopes at ``index`` (an index array)."""
        return PolytopeBatch(*(getattr(self, f.name)[index] for f in fields(self)))


def _Clip01(x):
    """x clipped to [0, 1] (NaN stays NaN): ``np.clip``'s result at half its call's cost."""
    return np.minimum(np.maximum(x, 0.0), 1.0)


def _SegmentParameters(a, e, b, c, f):
    """(s, t) in [0, 1] of the closest points p0 + s d1, q0 + t d2 of two segments of
    non-zero length (Ericson, §5.1.9), broadcast; a = d1·d1, e = d2·d2, b = d1·d2, c = d1·r,
    f = d2·r with r = p0 − q0. Parallel segments (zero denominator) start from s = 0."""
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-12 * a * e, _Clip01((b * f - c * e) / denom), 0.0)
        t = (b * s + f) / e
        s = np.where(t < 0.0, _Clip01(-c / a), np.where(t > 1.0, _Clip01((b - c) / a), s))
    return s, _Clip01(t)


def ClosestSegmentSegment(p0, p1, q0, q1):
    """Closest points of segments [p0, p1] and [q0, q1] (Ericson, §5.1.9), broadcast.

    Returns:
        (x on the first, y on the second), each shaped like the broadcast inputs.
    """
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    point1 = a <= _EPS
    point2 = e <= _EPS
    safe_a = np.where(point1, 1.0, a)
    safe_e = np.where(point2, 1.0, e)
    s, t = _SegmentParameters(safe_a, safe_e, b, c, f)
    # Degenerate segments (points).
    s = np.where(point2, np.clip(-c / safe_a, 0, 1), s)
    t = np.where(point2, 0.0, t)
    s = np.where(point1, 0.0, s)
    t = np.where(point1, np.clip(f / safe_e, 0, 1), t)
    s = np.where(point1 & point2, 0.0, s)
    t = np.where(point1 & point2, 0.0, t)
    return p0 + s[..., None] * d1, q0 + t[..., None] * d2


@dataclass
class Closest:
    """The closest points of a segment and K polytopes (m, the polytopes' frame).

    Attributes:
        distance: The segment's distance to each polytope, (K,).
        x, y: Its closest pair, on the segment and on the polytope, (K, 3).
        end_distance: Each end's (a, b) distance to each polytope, (K, 2).
        end_y: Each end's closest point on the polytope, (K, 2, 3).
        edge_distance: The segment's distance to each edge, (K, E).
        edge_x, edge_y: Those closest pairs, on the segment and on the edge, (K, E, 3).
        intersects: Whether the segment enters the polytope, (K,); where True the other
            values are meaningless.
    """

    distance: np.ndarray
    x: np.ndarray
    y: np.ndarray
    end_distance: np.ndarray
    end_y: np.ndarray
    edge_distance: np.ndarray
    edge_x: np.ndarray
    edge_y: np.ndarray
    intersects: np.ndarray


def SegmentPolytopes(a: np.ndarray, b: np.ndarray, batch: PolytopeBatch) -> "Closest":
    """Closest points between the segment [a, b] and each polytope of a batch — overall, from
    each end of the segment, and to each edge.

    The features' own closest points matter to a clearance constraint: the segment's distance
    is the least of its ends' and its edges' distances, and where two are nearly equal (a
    segment lying along a face, closest to the face's top edge and almost as close to its
    bottom edge) a constraint on the closest one alone lets the segment pivot about it and
    bring the other in.

    Args:
        a, b: The segment's ends (m), in the polytopes' frame, shape (3,).
        batch: The K polytopes.

    Returns:
        A :class:`Closest`.
    """
    K = len(batch.normals)
    n = batch.normals  # (K, F, 3)
    ends = np.array((a, b))  # (2, 3)
    h = n @ ends.T - batch.offsets[:, :, None]  # (K, F, 2): each end's height over each face
    da, db = h[..., 0], h[..., 1]
    # Does the segment enter the polytope? Clip it by every face's half-space (Cyrus–Beck):
    # it enters through faces with da > 0 (at t = da/(da − db)) and leaves through db > 0.
    with np.errstate(divide="ignore", invalid="ignore"):
        t_cross = da / (da - db)
    intersects = np.where(da > 0.0, t_cross, 0.0).max(axis=1) <= np.where(
        db > 0.0, t_cross, 1.0
    ).min(axis=1)

    # Each end's projection on the faces it lies outside of, where inside the triangle.
    proj = ends - h[..., None] * n[:, :, None, :]  # (K, F, 2, 3)
    side = proj @ batch.side_normals_T  # (K, F, 2, 3): each side's normal · the projection
    inside = (h > 0.0) & (side >= batch.side_offsets[:, :, None, :]).all(axis=-1)
    face_d = np.where(inside, h, np.inf)  # (K, F, 2)
    face_best = face_d.argmin(axis=1)  # (K, 2)
    k = np.arange(K)[:, None]
    end = np.arange(2)[None, :]
    face_min = face_d[k, face_best, end]  # (K, 2)
    face_y = proj[k, face_best, end]  # (K, 2, 3)
    # Each end against each edge: t = (end − e0)·d2 / |d2|², as end·d2 − e0·d2.
    e0, d2 = batch.edge_starts, batch.edge_vectors  # (K, E, 3)
    Ee = batch.edge_lengths2
    e0d2 = batch.edge_start_dots  # (K, E)
    t = (np.swapaxes(d2 @ ends.T, 1, 2) - e0d2[:, None]) / Ee[:, None]  # (K, 2, E)
    edge_y = e0[:, None] + _Clip01(t)[..., None] * d2[:, None]  # (K, 2, E, 3)
    gap = ends[None, :, None, :] - edge_y
    edge_d2 = np.einsum("kpei,kpei->kpe", gap, gap)
    edge_best = edge_d2.argmin(axis=2)  # (K, 2)
    edge_min = np.sqrt(edge_d2[k, end, edge_best])
    end_use_face = face_min < edge_min
    end_d = np.where(end_use_face, face_min, edge_min)  # (K, 2)
    end_y = np.where(end_use_face[..., None], face_y, edge_y[k, end, edge_best])  # (K, 2, 3)

    # The segment against each edge (Ericson, Real-Time Collision Detection, §5.1.9), with
    # r = a − e0: d2·r = d2·a − e0·d2 and d1·r = d1·a − d1·e0.
    d1 = b - a
    A = float(d1 @ d1)
    f = d2 @ a - e0d2  # (K, E)
    if A <= _EPS:  # the segment is a point
        s = np.zeros_like(f)
        t = _Clip01(f / Ee)
    else:
        s, t = _SegmentParameters(A, Ee, d2 @ d1, float(d1 @ a) - e0 @ d1, f)
    x = a + s[..., None] * d1
    y = e0 + t[..., None] * d2
    gap = x - y
    seg_d2 = np.einsum("kei,kei->ke", gap, gap)
    seg_best = seg_d2.argmin(axis=1)
    kk = np.arange(K)
    seg_min = np.sqrt(seg_d2[kk, seg_best])

    # The segment's closest pair: from the better end, or from an edge.
    better = end_d.argmin(axis=1)
    use_end = end_d[kk, better] <= seg_min
    X = np.where(use_end[:, None], ends[better], x[kk, seg_best])
    Y = np.where(use_end[:, None], end_y[kk, better], y[kk, seg_best])
    D = np.minimum(end_d[kk, better], seg_min)
    return Closest(D, X, Y, end_d, end_y, np.sqrt(seg_d2), x, y, intersects)


def TransformPolytope(polytope: Polytope, R: np.ndarray, p: np.ndarray) -> Polytope:
    """The same polytope expressed in another frame: x' = R x + p (R (3, 3), p (3,))."""
    out = Polytope.__new__(Polytope)
    out.normals = polytope.normals @ R.T
    out.offsets = polytope.offsets + out.normals @ p
    out.side_normals = polytope.side_normals @ R.T
    out.side_offsets = polytope.side_offsets + out.side_normals @ p
    out.edge_starts = polytope.edge_starts @ R.T + p
    out.edge_vectors = polytope.edge_vectors @ R.T
    out.edge_lengths2 = polytope.edge_lengths2
    out.edge_sharp = polytope.edge_sharp
    return out


def SegmentPoints(a: np.ndarray, b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The point of segment [a, b] closest to each of ``points`` (k, 3), shape (k, 3)."""
    d = b - a
    length2 = float(d @ d)
    if length2 <= _EPS:
        return np.broadcast_to(a, points.shape).copy()
    t = np.clip((points - a) @ d / length2, 0.0, 1.0)
    return a + t[:, None] * d
