"""Tests of the closed-form segment–polytope distances (vf_drake.clearance.capsule_distance).

The ground truth is SceneGraph's point query (exact for boxes and convex meshes, Drake's table:
≤ 6e-15 m) minimised along the segment — the distance to a convex shape is convex along a line.
"""

import numpy as np
import pytest
from pydrake.geometry import (
    Box,
    Convex,
    GeometryInstance,
    ProximityProperties,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform
from scipy.optimize import minimize_scalar

from vf_drake.clearance.capsule_distance import (
    ClosestSegmentSegment,
    Polytope,
    PolytopeBatch,
    SegmentPoints,
    SegmentPolytopes,
    TransformPolytope,
)
from vf_drake.errors import FixtureError
from vf_drake.model_paths import MODELS_DIR

WALL_PIECE = MODELS_DIR / "phantoms" / "sinus_passage" / "wall_02_04.obj"


class PointDistance:
    """SceneGraph's exact point-to-shape signed distance, for one anchored shape at identity."""

    def __init__(self, shape):
        self.scene_graph = SceneGraph()
        source = self.scene_graph.RegisterSource("test")
        instance = GeometryInstance(RigidTransform(), shape, "shape")
        instance.set_proximity_properties(ProximityProperties())
        self.scene_graph.RegisterAnchoredGeometry(source, instance)
        self.context = self.scene_graph.CreateDefaultContext()
        self.query = self.scene_graph.get_query_output_port().Eval(self.context)

    def __call__(self, p) -> float:
        return self.query.ComputeSignedDistanceToPoint(np.asarray(p, dtype=float))[0].distance

    def segment(self, a, b) -> float:
        """min over the segment [a, b] of the point distance (m), to ~1e-12."""
        result = minimize_scalar(
            lambda t: self(a + t * (b - a)),
            bounds=(0.0, 1.0),
            method="bounded",
            options={"xatol": 1e-13},
        )
        return min(result.fun, self(a), self(b))


def random_segments(rng, centre, count, spread):
    """Segments around ``centre``: random, nearly parallel to z (along a wall), and points."""
    for k in range(count):
        axis = rng.normal(size=3)
        if k % 2:
            axis = np.array([0.0, 0.0, 1.0]) + rng.normal(size=3) * [0.3, 0.1, 0.0]
        axis /= np.linalg.norm(axis)
        c = centre + rng.normal(size=3) * spread
        length = 0.0 if k % 7 == 0 else rng.uniform(0.001, 0.09)
        yield c - axis * length / 2, c + axis * length / 2


@pytest.mark.parametrize("shape_name", ["box", "wall_piece"])
def test_segment_polytope_distance_is_exact(shape_name):
    """Distances, witnesses and the 'enters' flag agree with SceneGraph's exact point query."""
    if shape_name == "box":
        shape = Box(0.003, 0.0015, 0.006)
        centre = np.zeros(3)
    else:
        shape = Convex(str(WALL_PIECE))
        hull = shape.GetConvexHull()
        centre = np.mean([hull.vertex(i) for i in range(hull.num_vertices())], axis=0)
    truth = PointDistance(shape)
    batch = PolytopeBatch.Stack([Polytope.FromShape(shape)])
    rng = np.random.default_rng(1)
    checked = entered = 0
    for a, b in random_segments(rng, centre, 160, 0.004):
        c = SegmentPolytopes(a, b, batch)
        exact = truth.segment(a, b)
        if c.intersects[0]:
            entered += 1
            assert exact <= 1e-12
            continue
        checked += 1
        assert exact > 0
        assert c.distance[0] == pytest.approx(exact, abs=1e-11)
        assert np.linalg.norm(c.x[0] - c.y[0]) == pytest.approx(c.distance[0], abs=1e-14)
        assert abs(truth(c.y[0])) < 1e-12  # on the surface
        assert np.linalg.norm(SegmentPoints(a, b, c.x[:1])[0] - c.x[0]) < 1e-14  # on S
        # Each end's own closest point, and each edge's.
        for end, p in enumerate((a, b)):
            assert c.end_distance[0, end] == pytest.approx(truth(p), abs=1e-12)
            assert np.linalg.norm(p - c.end_y[0, end]) == pytest.approx(
                c.end_distance[0, end], abs=1e-14
            )
        gaps = np.linalg.norm(c.edge_x[0] - c.edge_y[0], axis=1)
        np.testing.assert_allclose(gaps, c.edge_distance[0], atol=1e-14)
        assert c.edge_distance[0].min() >= c.distance[0] - 1e-14
    assert checked > 80 and entered > 5


def test_batch_of_different_polytopes_pads_without_changing_results():
    """A batch mixing a box and a convex piece (padded) gives each its own distance."""
    box = Polytope.FromShape(Box(0.003, 0.0015, 0.006))
    piece = Polytope.FromShape(Convex(str(WALL_PIECE)))
    a, b = np.array([0.01, 0.0, -0.02]), np.array([0.004, 0.002, 0.06])
    together = SegmentPolytopes(a, b, PolytopeBatch.Stack([box, piece])).distance
    alone = [SegmentPolytopes(a, b, PolytopeBatch.Stack([p])).distance[0] for p in (box, piece)]
    np.testing.assert_allclose(together, alone, rtol=0, atol=1e-15)
    batch = PolytopeBatch.Stack([box, piece]).Take(np.array([1]))
    assert SegmentPolytopes(a, b, batch).distance[0] == pytest.approx(alone[1], abs=1e-15)


def test_transformed_polytope_keeps_distances():
    """Moving both the polytope and the segment by the same pose leaves the distance alone."""
    X = RigidTransform(np.array([0.1, -0.2, 0.3]))
    X.set_rotation(X.rotation().MakeXRotation(0.4) @ X.rotation().MakeZRotation(-1.1))
    R, p = X.rotation().matrix(), X.translation()
    box = Polytope.FromShape(Box(0.003, 0.0015, 0.006))
    a, b = np.array([0.004, 0.001, -0.01]), np.array([0.005, 0.0, 0.02])
    here = SegmentPolytopes(a, b, PolytopeBatch.Stack([box]))
    moved = TransformPolytope(box, R, p)
    there = SegmentPolytopes(R @ a + p, R @ b + p, PolytopeBatch.Stack([moved]))
    assert there.distance[0] == pytest.approx(here.distance[0], abs=1e-15)
    np.testing.assert_allclose(there.end_distance, here.end_distance, atol=1e-15)


def test_closest_segment_segment_matches_brute_force():
    """Ericson's closest points, including parallel, crossing and degenerate segments."""
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 1.0, 801)
    cases = [
        (np.zeros(3), np.array([1.0, 0, 0]), np.array([0.2, 1.0, 0]), np.array([0.7, 1.0, 0])),
        (np.zeros(3), np.array([1.0, 0, 0]), np.array([0.5, -1.0, 0]), np.array([0.5, 1.0, 0])),
        (np.zeros(3), np.zeros(3), np.array([0.5, -1.0, 1]), np.array([0.5, 1.0, 1])),
        (np.ones(3), np.ones(3), np.zeros(3), np.zeros(3)),
    ] + [tuple(rng.normal(size=(4, 3))) for _ in range(30)]
    for p0, p1, q0, q1 in cases:
        x, y = ClosestSegmentSegment(p0, p1, q0, q1)
        P = p0 + t[:, None] * (p1 - p0)
        Q = q0 + t[:, None] * (q1 - q0)
        brute = np.min(np.linalg.norm(P[:, None, :] - Q[None, :, :], axis=2))
        assert np.linalg.norm(x - y) <= brute + 1e-12
        assert np.linalg.norm(x - y) >= brute - 2e-3  # the grid's resolution


def test_only_corner_edges_are_sharp():
    """A box's 12 edges are corners; a wall piece's hull (triangles) has 18 edges, of which the
    6 diagonals of its nearly flat quads are not."""
    box = Polytope.FromShape(Box(0.003, 0.0015, 0.006))
    assert len(box.edge_sharp) == 12 and box.edge_sharp.all()
    piece = Polytope.FromShape(Convex(str(WALL_PIECE)))
    assert len(piece.edge_sharp) == 18 and piece.edge_sharp.sum() == 12


def test_polytope_of_a_sphere_is_refused():
    with pytest.raises(FixtureError, match="Sphere is not a polytope"):
        Polytope.FromShape(Sphere(0.01))
