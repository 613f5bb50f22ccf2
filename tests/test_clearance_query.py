"""Tests of ClearanceQuery: pairs, distances and witnesses from SceneGraph's scene."""

import numpy as np
import pytest
from pydrake.geometry import (
    Capsule,
    CollisionFilterDeclaration,
    Convex,
    GeometrySet,
    HalfSpace,
    Mesh,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix

from vf_drake.clearance.query import ClearanceQuery
from vf_drake.errors import FixtureError

from clearance_scene import WALL, MakeClearanceScene, ObstacleBody, SetQ

#: A box, a sphere, a capsule and a half-space around the shaft, each ~1 mm from it at q = 0.
OBSTACLES = (
    WALL,
    ("ball", Sphere(0.003), RigidTransform([-0.0015 - 0.001 - 0.003, 0.0, 0.34])),
    (
        "bar",
        Capsule(0.002, 0.03),
        RigidTransform(RotationMatrix.MakeYRotation(np.pi / 2), [0.0, -0.0057, 0.35]),
    ),
    ("floor", HalfSpace(), RigidTransform([0.0, 0.0, 0.2885])),
)


@pytest.fixture(scope="module")
def scene():
    return MakeClearanceScene(OBSTACLES)


def make_query(plant, forbidden=("wall", "ball", "bar", "floor"), **kw):
    robot = [plant.GetBodyByName("tool")]
    bodies = [ObstacleBody(plant, name) for name in forbidden]
    options = {"skip_filtered": False, "broadphase": "bounds", "narrowphase": "exact"} | kw
    return ClearanceQuery(
        plant,
        [(b, list(plant.GetCollisionGeometriesForBody(b))) for b in robot],
        [(b, list(plant.GetCollisionGeometriesForBody(b))) for b in bodies],
        **options,
    )


def configurations(seed=0, count=12):
    rng = np.random.default_rng(seed)
    scale = np.array([0.0008, 0.0008, 0.0008, 0.01, 0.01, 0.3, 0.001])
    return [rng.normal(size=7) * scale for _ in range(count)]


def shaft_truth(tick, pair, samples=4001) -> float:
    """φ of the shaft (capsule r = 1.5 mm) to the pair's forbidden geometry: SceneGraph's exact
    point distance minimised along the capsule's axis (dense samples, then refined)."""
    query = tick.query_object()
    X = query.GetPoseInWorld(pair.robot_geometry)
    a, b = X @ np.array([0, 0, -0.0435]), X @ np.array([0, 0, 0.0435])

    def phi(t):
        hits = query.ComputeSignedDistanceToPoint(a + t * (b - a))
        return next(h.distance for h in hits if h.id_G == pair.forbidden_geometry)

    t = np.linspace(0.0, 1.0, samples)
    values = [phi(x) for x in t]
    k = int(np.argmin(values))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, samples - 1)]
    for _ in range(60):  # golden-section on the bracket: φ is convex along the axis
        m1, m2 = lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo)
        lo, hi = (lo, m2) if phi(m1) < phi(m2) else (m1, hi)
    return min(phi(0.5 * (lo + hi)), values[k]) - 0.0015


def test_exact_distances_match_scenegraph_point_queries(scene):
    """Box, sphere, capsule and half-space: each geometry's closest pair is exact (1e-9 m); its
    other features' pairs (the shaft's ends, the box's edges) are no closer, and every witness
    lies on its shape."""
    _, plant, tick = scene
    query = make_query(plant)
    seen = set()
    for q in configurations():
        SetQ(tick, q)
        pairs = query.Pairs(tick.plant_context, 0.003)
        best = {}
        for pair in pairs:
            if query.Name(pair.robot_geometry) != "straight_tool::shaft_collision":
                continue
            assert pair.exact
            key = pair.forbidden_geometry.get_value()
            best[key] = min(best.get(key, (np.inf, pair))[0], pair.distance), pair
            gap = pair.p_WR - pair.p_WF
            assert np.linalg.norm(gap) == pytest.approx(abs(pair.distance), abs=1e-12)
            assert np.linalg.norm(pair.normal_W) == pytest.approx(1.0, abs=1e-12)
            if pair.distance > 1e-9:
                np.testing.assert_allclose(gap / pair.distance, pair.normal_W, atol=1e-9)
            on_forbidden = tick.query_object().ComputeSignedDistanceToPoint(pair.p_WF)
            phi = next(h.distance for h in on_forbidden if h.id_G == pair.forbidden_geometry)
            assert abs(phi) < 1e-12
            # The robot witness is on the shaft's surface, and the same point in its body frame.
            X_WB = plant.EvalBodyPoseInWorld(tick.plant_context, plant.get_body(pair.robot_body))
            np.testing.assert_allclose(X_WB @ pair.p_BR, pair.p_WR, atol=1e-12)
            X_WG = tick.query_object().GetPoseInWorld(pair.robot_geometry)
            a, b = X_WG @ np.array([0, 0, -0.0435]), X_WG @ np.array([0, 0, 0.0435])
            t = np.clip((pair.p_WR - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
            assert np.linalg.norm(pair.p_WR - a - t * (b - a)) == pytest.approx(0.0015, abs=1e-12)
        for distance, pair in best.values():
            seen.add(query.Name(pair.forbidden_geometry))
            truth = shaft_truth(tick, pair)
            assert distance == pytest.approx(truth, abs=1e-9)
        assert [p.distance for p in pairs] == sorted(p.distance for p in pairs)
    assert seen == {f"obstacles::{n}_collision" for n in ("wall", "ball", "bar")} | {
        "floor_collision"
    }


def test_bounds_broadphase_finds_what_scenegraph_finds():
    """The numpy broadphase keeps every pair SceneGraph's pairwise query would. (That query
    throws for a scene with a half-space — Drake measures those only against spheres.)"""
    _, plant, tick = MakeClearanceScene(OBSTACLES[:3])
    ours = make_query(plant, forbidden=("wall", "ball", "bar"))
    theirs = make_query(plant, forbidden=("wall", "ball", "bar"), broadphase="scene_graph")
    for q in configurations(seed=1):
        SetQ(tick, q)
        a = ours.Pairs(tick.plant_context, 0.002)
        b = theirs.Pairs(tick.plant_context, 0.002)
        key = [(p.robot_geometry, p.forbidden_geometry, round(p.distance, 12)) for p in a]
        assert key == [(p.robot_geometry, p.forbidden_geometry, round(p.distance, 12)) for p in b]


def test_scenegraph_narrowphase_never_underestimates(scene):
    """FCL's capsule distances are upper bounds of the exact ones (its witnesses lie on the
    shapes), within 1 nm; the sphere's (Drake's own formula) are the exact ones."""
    _, plant, tick = scene
    exact = make_query(plant, forbidden=("wall", "ball", "bar"))
    fcl = make_query(plant, forbidden=("wall", "ball", "bar"), narrowphase="scene_graph")
    for q in configurations(seed=2):
        SetQ(tick, q)
        a = {}  # the closest exact pair of each geometry pair (Pairs lists closest first)
        for p in exact.Pairs(tick.plant_context, 0.004):
            a.setdefault((p.robot_geometry, p.forbidden_geometry), p)
        for p in fcl.Pairs(tick.plant_context, 0.004):
            assert not p.exact
            key = (p.robot_geometry, p.forbidden_geometry)
            if key in a:
                assert p.distance >= a[key].distance - 1e-9
                if exact.Name(p.forbidden_geometry) == "obstacles::ball_collision":
                    assert p.distance == pytest.approx(a[key].distance, abs=1e-9)


def test_limit_keeps_the_closest(scene):
    _, plant, tick = scene
    query = make_query(plant)
    SetQ(tick, np.zeros(7))
    every = query.Pairs(tick.plant_context, 0.003)
    first = query.Pairs(tick.plant_context, 0.003, limit=2)
    assert len(every) >= 3
    assert [p.distance for p in first] == [p.distance for p in every[:2]]


def test_filtered_pairs_are_skipped_only_when_asked():
    diagram, plant, tick = MakeClearanceScene()
    scene_graph = diagram.GetSubsystemByName("scene_graph")
    context = scene_graph.GetMyMutableContextFromRoot(tick.root)
    tool = GeometrySet(plant.GetBodyFrameIdOrThrow(plant.GetBodyByName("tool").index()))
    wall = GeometrySet(plant.GetBodyFrameIdOrThrow(plant.GetBodyByName("wall").index()))
    scene_graph.collision_filter_manager(context).Apply(
        CollisionFilterDeclaration().ExcludeBetween(tool, wall)
    )
    SetQ(tick, np.zeros(7))
    assert (
        make_query(plant, forbidden=("wall",), skip_filtered=True).Pairs(tick.plant_context, 0.003)
        == []
    )
    assert len(make_query(plant, forbidden=("wall",)).Pairs(tick.plant_context, 0.003)) >= 1


def test_options_are_checked(scene):
    _, plant, _ = scene
    with pytest.raises(FixtureError, match="broadphase must be 'bounds' or 'scene_graph'"):
        make_query(plant, broadphase="aabb")
    with pytest.raises(FixtureError, match="narrowphase must be 'exact' or 'scene_graph'"):
        make_query(plant, narrowphase="gjk")


def test_a_half_space_that_scenegraph_moves_is_refused():
    """On a welded body SceneGraph moves it in FCL's tree, which it can crash (Drake #19263)."""
    _, plant, tick = MakeClearanceScene(OBSTACLES, half_spaces_on_world=False)
    query = make_query(plant)
    with pytest.raises(FixtureError, match=r"'obstacles::floor_collision' is not on the world"):
        query.Pairs(tick.plant_context, 0.003)


def _write_l_prism(path) -> str:
    """A closed, outward-wound L-shaped prism (3 of its hull's 3.5 unit volumes) as .obj."""
    corners = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]
    n = len(corners)
    lines = [f"v {x} {y} {z}" for z in (0, 1) for x, y in corners]
    for a, b, c in ((0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)):  # bottom and top
        lines += [f"f {a + 1} {c + 1} {b + 1}", f"f {a + n + 1} {b + n + 1} {c + n + 1}"]
    for i in range(n):  # the sides
        j = (i + 1) % n
        lines += [f"f {i + 1} {j + 1} {j + n + 1}", f"f {i + 1} {j + n + 1} {i + n + 1}"]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.mark.parametrize("declared_convex", [False, True])
def test_a_concave_forbidden_mesh_is_refused_unless_declared_convex(tmp_path, declared_convex):
    """SceneGraph measures a Mesh as its hull, which would forbid the L's notch too."""
    obj = _write_l_prism(tmp_path / "notched.obj")
    shape = Convex(obj, 0.002) if declared_convex else Mesh(obj, 0.002)
    notched = ("notched", shape, RigidTransform([0.006, -0.002, 0.33]))
    _, plant, tick = MakeClearanceScene((notched,))
    query = make_query(plant, forbidden=("notched",))
    if declared_convex:  # the hull is the region meant
        assert query.Pairs(tick.plant_context, 0.003) is not None
        return
    with pytest.raises(
        FixtureError, match=r"mesh 'obstacles::notched_collision' \(86% of its hull"
    ):
        query.Pairs(tick.plant_context, 0.003)


def test_a_convex_forbidden_mesh_is_measured(tmp_path):
    """A convex Mesh needs no declaration (here a box as .obj, wound inward)."""
    corners = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    obj = tmp_path / "cube.obj"
    obj.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in corners)
        + "".join("f " + " ".join(map(str, f)) + "\n" for f in faces)
    )
    cube = ("cube", Mesh(str(obj), 0.004), RigidTransform([0.0028, -0.002, 0.33]))
    _, plant, tick = MakeClearanceScene((cube,))
    SetQ(tick, np.zeros(7))
    pairs = make_query(plant, forbidden=("cube",)).Pairs(tick.plant_context, 0.003)
    assert pairs and pairs[0].distance == pytest.approx(0.0028 - 0.0015, abs=1e-6)


def test_box_is_not_a_polytope_of_the_robot(scene):
    """A box or cylinder on the robot is measured by SceneGraph (not the closed form)."""
    _, plant, tick = scene
    query = make_query(plant, forbidden=("wall",))
    SetQ(tick, np.zeros(7))
    query.Pairs(tick.plant_context, 0.003)
    exact = {query.Name(r.gid): r.exact for r in query.robot}
    assert exact == {
        "straight_tool::shaft_collision": True,
        "straight_tool::handle_collision": False,
    }


def test_candidates_provably_out_of_reach_skip_the_exact_query(monkeypatch):
    """While the shaft stays further from its broadphase candidates than the influence distance
    by more than it has moved since they were measured, no exact query runs — and the pairs are
    those a fresh query finds, tick after tick, as the shaft drifts toward the wall and in."""
    import vf_drake.clearance.query as query_module

    _, plant, tick = MakeClearanceScene()
    calls = []
    exact = query_module.SegmentPolytopes
    monkeypatch.setattr(query_module, "SegmentPolytopes", lambda *a: calls.append(1) or exact(*a))
    cached = make_query(plant, forbidden=("wall",))
    reach = 0.0005
    found, measured = [], []
    for k in range(61):  # the stage moves toward the wall, 10 µm a tick: φ 0.79 → 0.19 mm
        q = np.zeros(7)
        q[0] = -0.0006 + 1e-5 * k
        SetQ(tick, q)
        before = len(calls)
        pairs = cached.Pairs(tick.plant_context, reach)
        measured.append(len(calls) - before)
        fresh = make_query(plant, forbidden=("wall",)).Pairs(tick.plant_context, reach)
        assert [(p.distance, p.feature) for p in pairs] == [(p.distance, p.feature) for p in fresh]
        found.append(len(pairs))
    assert found[0] == 0 and found[-1] > 0  # out of reach at first, in reach by the end
    # Measured on the first tick, then skipped while the 0.29 mm margin lasts, then every tick.
    skipped = [k for k, m in enumerate(measured) if not m]
    assert measured[0] == 1 and skipped == list(range(1, len(skipped) + 1))
    assert 20 <= len(skipped) <= 29
