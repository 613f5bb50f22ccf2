"""The conservative shape bounds of the broadphase (vf_drake.clearance.shape_bounds)."""

import math

import numpy as np
import pytest
from pydrake.geometry import (
    Box,
    Capsule,
    Convex,
    Cylinder,
    Ellipsoid,
    GeometryInstance,
    HalfSpace,
    ProximityProperties,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform

from vf_drake.clearance.shape_bounds import (
    BoundingCapsule,
    BoundingSphere,
    HalfSpaces,
    SegmentPointDistances,
)
from vf_drake.errors import FixtureError
from vf_drake.model_paths import MODELS_DIR

SHAPES = {
    "box": Box(0.02, 0.01, 0.04),
    "capsule": Capsule(0.005, 0.03),
    "cylinder": Cylinder(0.008, 0.02),
    "sphere": Sphere(0.01),
    "ellipsoid": Ellipsoid(0.01, 0.02, 0.005),
    "convex": Convex(str(MODELS_DIR / "phantoms" / "sinus_passage" / "face_03.obj")),
}


def inside_points(shape, count=4000, seed=0):
    """Random points inside ``shape`` (SceneGraph's point query φ < 0), shape (k, 3)."""
    scene_graph = SceneGraph()
    source = scene_graph.RegisterSource("test")
    instance = GeometryInstance(RigidTransform(), shape, "shape")
    instance.set_proximity_properties(ProximityProperties())
    scene_graph.RegisterAnchoredGeometry(source, instance)
    query = scene_graph.get_query_output_port().Eval(scene_graph.CreateDefaultContext())
    centre, radius = BoundingSphere(shape)
    rng = np.random.default_rng(seed)
    points = centre + rng.uniform(-radius, radius, (count, 3))
    keep = [p for p in points if query.ComputeSignedDistanceToPoint(p)[0].distance < 0.0]
    return np.array(keep)


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_bounds_contain_the_shape(name):
    """Every inside point is in every half-space, the bounding sphere and the capsule."""
    shape = SHAPES[name]
    points = inside_points(shape)
    assert len(points) > 100
    normals, offsets = HalfSpaces(shape)
    if name in ("box", "convex"):
        assert len(offsets) >= 6
        assert np.all(points @ normals.T <= offsets + 1e-12)
    else:
        assert len(offsets) == 0
    centre, radius = BoundingSphere(shape)
    assert np.all(np.linalg.norm(points - centre, axis=1) <= radius + 1e-12)
    a, b, rho = BoundingCapsule(shape)
    assert np.all(SegmentPointDistances(a, b, points) <= rho + 1e-12)


def test_capsule_and_sphere_bounds_are_exact():
    """A capsule's and a sphere's bounding capsule are the shapes themselves."""
    a, b, rho = BoundingCapsule(Capsule(0.005, 0.03))
    np.testing.assert_allclose([a, b], [[0, 0, -0.015], [0, 0, 0.015]])
    assert rho == 0.005
    a, b, rho = BoundingCapsule(Sphere(0.01))
    np.testing.assert_allclose([a, b], np.zeros((2, 3)))
    assert rho == 0.01


def test_half_space_bounds():
    normals, offsets = HalfSpaces(HalfSpace())
    np.testing.assert_allclose(normals, [[0, 0, 1]])
    np.testing.assert_allclose(offsets, [0])
    assert BoundingSphere(HalfSpace())[1] == math.inf
    with pytest.raises(FixtureError, match="a half-space cannot be robot geometry"):
        BoundingCapsule(HalfSpace())


def test_segment_point_distances_match_brute_force():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=3), rng.normal(size=3)
    points = rng.normal(size=(50, 3))
    t = np.linspace(0, 1, 20001)[:, None]
    samples = a + t * (b - a)
    brute = np.min(np.linalg.norm(samples[None] - points[:, None], axis=2), axis=1)
    np.testing.assert_allclose(SegmentPointDistances(a, b, points), brute, atol=1e-4)
    assert np.all(SegmentPointDistances(a, b, points) <= brute + 1e-12)
    np.testing.assert_allclose(
        SegmentPointDistances(a, a, points), np.linalg.norm(points - a, axis=1)
    )
