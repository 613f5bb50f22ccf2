"""Conservative bounds of SceneGraph shapes, for a cheap broadphase of clearance queries.

:class:`~vf_drake.fixtures.keep_clear.KeepClear` asks SceneGraph for the signed distance of
only those (robot, forbidden) geometry pairs that might lie within its influence distance.
Which those are follows from bounds that contain each shape:

* a forbidden shape G is contained in half-spaces {x : nᵀx ≤ c} (a box's six faces, a convex
  mesh's hull faces, a half-space itself) and in a bounding sphere;
* a robot shape R is contained in a bounding capsule (a segment [a, b] and a radius ρ).

For any x in the capsule and y in G, |x − y| ≥ nᵀx − nᵀy ≥ min(nᵀa, nᵀb) − ρ − c, and likewise
|x − y| ≥ dist(segment, centre) − ρ − R for the sphere; so the largest of these numbers is a
lower bound of the distance from R to G (a negative bound says nothing). Pairs whose bound
exceeds the influence distance cannot be within it and are not queried.

All arrays are in the shape's geometry frame G, in metres.
"""

import math

import numpy as np
from pydrake.geometry import (
    Box,
    Capsule,
    Convex,
    Cylinder,
    Ellipsoid,
    HalfSpace,
    Mesh,
    Sphere,
)

from vf_drake.errors import FixtureError


def HalfSpaces(shape) -> tuple[np.ndarray, np.ndarray]:
    """Half-spaces {x : nᵀx ≤ c} whose intersection contains ``shape``.

    Returns:
        (normals (k, 3), offsets (k,)); k = 0 for round shapes (their bounding sphere serves).
    """
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2.0
        normals = np.vstack((np.eye(3), -np.eye(3)))
        return normals, np.r_[half, half]
    if isinstance(shape, HalfSpace):
        # Drake's half-space: the solid is z ≤ 0 of its frame.
        return np.array([[0.0, 0.0, 1.0]]), np.zeros(1)
    if isinstance(shape, (Convex, Mesh)):
        hull = shape.GetConvexHull()
        normals = np.array([hull.face_normal(f) for f in range(hull.num_faces())])
        points = np.array(
            [hull.vertex(hull.element(f).vertex(0)) for f in range(hull.num_faces())]
        )
        return normals, np.einsum("ij,ij->i", normals, points)
    return np.zeros((0, 3)), np.zeros(0)


def BoundingSphere(shape) -> tuple[np.ndarray, float]:
    """A sphere (centre (3,), radius) that contains ``shape``; radius ∞ for a half-space."""
    if isinstance(shape, Sphere):
        return np.zeros(3), shape.radius()
    if isinstance(shape, Box):
        return np.zeros(3), 0.5 * math.sqrt(
            shape.width() ** 2 + shape.depth() ** 2 + shape.height() ** 2
        )
    if isinstance(shape, Capsule):
        return np.zeros(3), shape.radius() + 0.5 * shape.length()
    if isinstance(shape, Cylinder):
        return np.zeros(3), math.hypot(shape.radius(), 0.5 * shape.length())
    if isinstance(shape, Ellipsoid):
        return np.zeros(3), max(shape.a(), shape.b(), shape.c())
    if isinstance(shape, (Convex, Mesh)):
        hull = shape.GetConvexHull()
        vertices = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        return centre, float(np.max(np.linalg.norm(vertices - centre, axis=1)))
    if isinstance(shape, HalfSpace):
        return np.zeros(3), math.inf
    raise FixtureError(f"no bounds for the shape {type(shape).__name__}")


def BoundingCapsule(shape) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule (segment ends a, b (3,), radius ρ) that contains ``shape``.

    Exact for capsules and spheres; a cylinder lies inside the capsule on its axis with its
    radius; a box inside the capsule on its longest axis whose radius is the half-diagonal of
    its cross-section; other shapes inside their bounding sphere.

    Raises:
        FixtureError: For a half-space (it has no bounded capsule).
    """
    if isinstance(shape, HalfSpace):
        raise FixtureError("a half-space cannot be robot geometry (it is unbounded)")
    if isinstance(shape, (Capsule, Cylinder)):
        half = np.array([0.0, 0.0, 0.5 * shape.length()])
        return -half, half, shape.radius()
    if isinstance(shape, Box):
        size = np.array([shape.width(), shape.depth(), shape.height()])
        axis = int(np.argmax(size))
        half = np.zeros(3)
        half[axis] = 0.5 * size[axis]
        others = np.delete(size, axis)
        return -half, half, 0.5 * math.hypot(*others)
    centre, radius = BoundingSphere(shape)
    return centre, centre.copy(), radius


def SegmentPointDistances(a: np.ndarray, b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distances (m) from the segment [a, b] to each of ``points`` (k, 3), shape (k,)."""
    d = b - a
    length2 = float(d @ d)
    r = points - a
    if length2 <= 0.0:
        return np.sqrt(np.einsum("ij,ij->i", r, r))
    t = np.clip(r @ d / length2, 0.0, 1.0)
    r = r - t[:, None] * d
    return np.sqrt(np.einsum("ij,ij->i", r, r))
