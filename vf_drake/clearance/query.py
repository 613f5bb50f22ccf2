"""Signed distances between chosen robot geometry and forbidden geometry, from SceneGraph.

:class:`ClearanceQuery` answers, for a QueryObject (the controller's plant at some q): which
(robot, forbidden) geometry pairs are within a distance, how far apart they are, and their
witness points and normal. Shapes, sizes and poses come from SceneGraph (its inspector and
``GetPoseInWorld``); the work is split in two phases:

* **broadphase** — ``"bounds"`` (default): each robot geometry's bounding capsule against each
  forbidden geometry's face half-spaces and bounding sphere
  (:mod:`vf_drake.clearance.shape_bounds`), in numpy, looking :data:`BROADPHASE_SKIN` farther
  than asked so that its candidates serve the queries that follow until the robot has moved
  that far; or ``"scene_graph"``: SceneGraph's own
  ``ComputeSignedDistancePairwiseClosestPoints`` over the whole scene (its AABB tree; much
  slower for many adjacent pieces on welded bodies, which it visits pair by pair although they
  are filtered; and it throws for a scene with a half-space, which Drake measures only against
  spheres).
* **narrowphase** — ``"exact"`` (default): for a robot capsule or sphere against a box, convex
  mesh, sphere, capsule or half-space, the closed-form distance of
  :mod:`vf_drake.clearance.capsule_distance` (FCL's GJK, behind SceneGraph's capsule queries,
  over-estimates these distances by tenths of a millimetre when a shaft lies along a wall);
  every other pair, a segment that enters a polytope (penetration deeper than the capsule's
  radius), and forbidden geometry on a moving body go to SceneGraph's
  ``ComputeSignedDistancePairClosestPoints``. Or
  ``"scene_graph"``: SceneGraph's pair query for every pair. Either way a half-space (which
  SceneGraph measures only against spheres) is measured against the robot geometry's bounding
  capsule in closed form: exact for capsules and spheres, conservative (closer) otherwise.
  A half-space must be on the world frame: SceneGraph moves one on a body (a welded one
  included) in FCL's AABB tree, which it can crash (Drake issue #19263), so it is refused.

The pair query ignores collision filters; pairs the model filters are skipped only when asked
(``skip_filtered``, for a default "environment" set).
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, HalfSpace, Mesh, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from vf_drake.clearance.capsule_distance import (
    ClosestSegmentSegment,
    Polytope,
    PolytopeBatch,
    SegmentPoints,
    SegmentPolytopes,
    TransformPolytope,
)
from vf_drake.clearance.hollow_meshes import HollowMeshes, HollowMeshMessage
from vf_drake.clearance.moving_half_spaces import MovingHalfSpaceMessage, MovingHalfSpaces
from vf_drake.clearance.shape_bounds import (
    BoundingCapsule,
    BoundingSphere,
    HalfSpaces,
)
from vf_drake.errors import FixtureError, format_choices
from vf_drake.geometry import norm3

BROADPHASES = ("bounds", "scene_graph")
NARROWPHASES = ("exact", "scene_graph")

#: Names of a pair's first features (then ``edge_<k>``): see :attr:`ClearancePair.feature`.
_FEATURES = ("closest", "end_a", "end_b")

#: Extra distance (m) asked of SceneGraph's pairwise broadphase before the exact narrowphase,
#: which may find a pair closer than FCL's estimate.
_PAIRWISE_SLACK = 1e-3

#: How much farther (m) than asked the numpy broadphase looks, so that its candidates serve
#: the queries that follow until an end of a robot capsule has moved that far (the skin of a
#: Verlet list): every point of a segment moves at most as far as its farther end.
BROADPHASE_SKIN = 0.5e-3


@dataclass(slots=True)
class ClearancePair:
    """The signed distance between one robot geometry and one forbidden geometry.

    Attributes:
        distance: φ (m); negative when they overlap (the penetration depth).
        p_WR: The witness point on the robot geometry, world (m), shape (3,).
        p_WF: The witness point on the forbidden geometry, world (m), shape (3,).
        normal_W: Unit normal from the forbidden geometry toward the robot; moving the robot's
            witness along it increases φ. Shape (3,).
        p_BR: The robot witness in its body's frame (m), shape (3,).
        robot_body: The robot geometry's body index.
        forbidden_body: The forbidden geometry's body index.
        p_BF: The forbidden witness in its body's frame (m), or None if that body is anchored.
        robot_geometry: The robot geometry's GeometryId.
        forbidden_geometry: The forbidden geometry's GeometryId.
        exact: True if the closed-form narrowphase computed it, False if SceneGraph did.
        feature: Which distance of the geometry pair this is: ``closest`` (theirs),
            ``end_a``/``end_b`` (from an end of the robot capsule's segment) or ``edge_<k>``
            (to the forbidden polytope's edge k). A capsule lying along a face gets a row for
            each, so that it cannot pivot about one into another.
    """

    distance: float
    p_WR: np.ndarray
    p_WF: np.ndarray
    normal_W: np.ndarray
    p_BR: np.ndarray
    robot_body: object
    forbidden_body: object
    p_BF: np.ndarray | None
    robot_geometry: object
    forbidden_geometry: object
    exact: bool
    feature: str = "closest"


def DistinctPlanes(normals: np.ndarray, offsets: np.ndarray, angle: float = 1e-3):
    """The planes less those within ``angle`` (rad) of an earlier one (a quad split in two
    triangles gives two). Any subset of a shape's bounding half-spaces still bounds it."""
    keep = []
    for i, n in enumerate(normals):
        if all(float(n @ normals[j]) < math.cos(angle) for j in keep):
            keep.append(i)
    return normals[keep], offsets[keep]


class _LazyQuery:
    """SceneGraph's QueryObject at a plant context, evaluated on first use."""

    def __init__(self, plant, plant_context):
        self._plant, self._context, self._query = plant, plant_context, None

    def __call__(self):
        if self._query is None:
            self._query = self._plant.get_geometry_query_input_port().Eval(self._context)
        return self._query


@dataclass
class _Robot:
    gid: object
    body: object
    R_BG: np.ndarray
    p_BG: np.ndarray
    a_G: np.ndarray
    b_G: np.ndarray
    radius: float
    exact: bool
    body_object: object = None
    # R_BG, p_BG as one transform (composed with X_WB in C++ each tick), and the capsule's
    # ends [a_G b_G; 1 1], (4, 2), so that X_WG's [R | p] @ ends_G = [a_W b_W].
    X_BG: RigidTransform = field(init=False)
    ends_G: np.ndarray = field(init=False)

    def __post_init__(self):
        self.X_BG = RigidTransform(RotationMatrix(self.R_BG), self.p_BG)
        self.ends_G = np.vstack((np.column_stack((self.a_G, self.b_G)), np.ones((1, 2))))

    @property
    def segment(self) -> bool:
        """True for a capsule (a segment core), False for a sphere (a point)."""
        return bool(np.any(self.a_G != self.b_G))


class _CandidateBatch:
    """One robot geometry's polytope candidates (``index``) as a batch, and the distance they
    were all at least at from the segment [a0, b0] when it was last measured.

    A segment whose ends each moved by at most δ is within δ of where it was, so it is still
    at least ``distance − δ`` from each candidate: while that exceeds the influence distance
    no candidate can give a row, and the exact query is skipped (:meth:`AllFarther`).
    """

    def __init__(self, index, batch):
        self.index = index
        self.batch = batch
        self._ends = None  # (a0, b0, their least distance to the candidates (m))

    def Measured(self, a, b, distance: float) -> None:
        """Records the candidates' least distance from [a, b] (−∞ if one was unmeasured)."""
        self._ends = (a.copy(), b.copy(), distance)

    def AllFarther(self, a, b, reach: float) -> bool:
        """True if every candidate is provably farther than ``reach`` (m) from [a, b]."""
        if self._ends is None:
            return False
        a0, b0, distance = self._ends
        moved = max(norm3(a - a0), norm3(b - b0))
        return distance - moved > reach


def _LargestNorm(rows: np.ndarray) -> float:
    """The largest Euclidean norm of the rows of an (R, 3) array."""
    return math.sqrt(float(np.einsum("ri,ri->r", rows, rows).max()))


def _kind(shape) -> str:
    if isinstance(shape, (Box, Convex, Mesh)):
        return "polytope"
    if isinstance(shape, Sphere):
        return "sphere"
    if isinstance(shape, Capsule):
        return "capsule"
    if isinstance(shape, HalfSpace):
        return "halfspace"
    return "other"


class ClearanceQuery:
    """Closest (robot, forbidden) geometry pairs of one plant, from its QueryObject.

    Args:
        plant: The finalized MultibodyPlant the geometry belongs to.
        robot: [(Body, [GeometryId])]: the robot bodies and their collision geometry.
        forbidden: [(Body, [GeometryId])]: the forbidden bodies and their collision geometry.
        skip_filtered: Skip pairs the model's collision filters exclude.
        broadphase: ``"bounds"`` or ``"scene_graph"`` (module docstring).
        narrowphase: ``"exact"`` or ``"scene_graph"`` (module docstring).
    """

    def __init__(self, plant, robot, forbidden, *, skip_filtered, broadphase, narrowphase):
        if broadphase not in BROADPHASES:
            raise FixtureError(
                f"broadphase must be {format_choices(BROADPHASES)}; got {broadphase!r}"
            )
        if narrowphase not in NARROWPHASES:
            raise FixtureError(
                f"narrowphase must be {format_choices(NARROWPHASES)}; got {narrowphase!r}"
            )
        self.plant = plant
        self.broadphase = broadphase
        self.narrowphase = narrowphase
        self._robot_in = robot
        self._forbidden_in = forbidden
        self._skip_filtered = skip_filtered
        self._ready = False

    # ------------------------------------------------------------------- set-up

    def _Build(self, query_object) -> None:
        """Reads shapes and fixed poses from SceneGraph (once: needs a QueryObject)."""
        inspector = query_object.inspector()
        if moving := MovingHalfSpaces(inspector):
            raise FixtureError(MovingHalfSpaceMessage(moving))
        self.names = {}
        self.robot = []
        for body, ids in self._robot_in:
            for gid in ids:
                shape = inspector.GetShape(gid)
                a, b, radius = BoundingCapsule(shape)
                X_BG = inspector.GetPoseInFrame(gid).GetAsMatrix34()
                exact = isinstance(shape, (Capsule, Sphere))
                self.robot.append(
                    _Robot(gid, body.index(), X_BG[:, :3], X_BG[:, 3], a, b, radius, exact, body)
                )
                self.names[gid] = inspector.GetName(gid)
        fixed, self.moving = [], []
        for body, ids in self._forbidden_in:
            anchored = self.plant.IsAnchored(body)
            for gid in ids:
                self.names[gid] = inspector.GetName(gid)
                shape = inspector.GetShape(gid)
                if not anchored:
                    self.moving.append((gid, body.index(), inspector.GetPoseInFrame(gid)))
                    continue
                X = query_object.GetPoseInWorld(gid).GetAsMatrix34()
                fixed.append((gid, body.index(), shape, X[:, :3], X[:, 3]))
        if hollow := HollowMeshes(inspector, [f[0] for f in fixed] + [m[0] for m in self.moving]):
            raise FixtureError(HollowMeshMessage(hollow))
        self.fixed_ids = [f[0] for f in fixed]
        self.fixed_bodies = [f[1] for f in fixed]
        self.fixed_index = {gid.get_value(): i for i, gid in enumerate(self.fixed_ids)}
        self.fixed_kind = np.array([_kind(f[2]) for f in fixed], dtype=object)
        self._polytopes_only = all(k == "polytope" for k in self.fixed_kind)
        if fixed:
            self._BuildBounds(fixed)
            self._BuildExact(fixed)
        self.filtered = set()
        if self._skip_filtered:
            everything = self.fixed_ids + [m[0] for m in self.moving]
            self.filtered = {
                (r.gid, f)
                for r in self.robot
                for f in everything
                if inspector.CollisionFiltered(r.gid, f)
            }
        self.radii = np.array([r.radius for r in self.robot])
        self._near = None  # (A, B, reach, candidates) of the broadphase's last answer
        self._batches = {}  # robot geometry j: its polytope candidates' _CandidateBatch
        self._robot_values = {r.gid.get_value() for r in self.robot}
        self._forbidden_values = {
            f.get_value() for f in self.fixed_ids + [m[0] for m in self.moving]
        }
        self._by_value = {r.gid.get_value(): r for r in self.robot}
        self._moving_frames = {m[0].get_value(): m for m in self.moving}
        self._ready = True

    def _BuildBounds(self, fixed) -> None:
        planes = []
        for _, _, shape, R, p in fixed:
            normals, offsets = DistinctPlanes(*HalfSpaces(shape))
            if not len(offsets):  # a plane that bounds nothing: 0ᵀx − ∞ = −∞
                normals, offsets = np.zeros((1, 3)), np.array([math.inf])
            n_W = normals @ R.T
            planes.append((n_W, offsets + n_W @ p))
        width = max(len(c) for _, c in planes)
        # Padded to the same number of planes per geometry (0ᵀx − ∞ bounds nothing).
        self.bound_normals = np.zeros((len(fixed), width, 3))
        self.bound_offsets = np.full((len(fixed), width), math.inf)
        for i, (n, c) in enumerate(planes):
            self.bound_normals[i, : len(c)] = n
            self.bound_offsets[i, : len(c)] = c
        self.bound_width = width
        spheres = [BoundingSphere(f[2]) for f in fixed]
        self.bound_centres = np.array([f[3] @ c + f[4] for f, (c, _) in zip(fixed, spheres)])
        self.bound_radii = np.array([r for _, r in spheres])

    def _BuildExact(self, fixed) -> None:
        """World-frame data of the fixed geometry the closed-form narrowphase handles."""
        self.slot = np.full(len(fixed), -1)  # index into the per-kind arrays below
        polytopes, spheres, capsules, halfspaces = [], [], [], []
        for i, (_, _, shape, R, p) in enumerate(fixed):
            kind = self.fixed_kind[i]
            if kind == "polytope":
                self.slot[i] = len(polytopes)
                polytopes.append(TransformPolytope(Polytope.FromShape(shape), R, p))
            elif kind == "sphere":
                self.slot[i] = len(spheres)
                spheres.append((p, shape.radius()))
            elif kind == "capsule":
                self.slot[i] = len(capsules)
                half = R[:, 2] * (0.5 * shape.length())
                capsules.append((p - half, p + half, shape.radius()))
            elif kind == "halfspace":
                self.slot[i] = len(halfspaces)
                halfspaces.append((R[:, 2], float(R[:, 2] @ p)))
        self.polytopes = PolytopeBatch.Stack(polytopes) if polytopes else None
        self.spheres = spheres
        self.capsules = capsules
        self.halfspaces = halfspaces

    # ------------------------------------------------------------------ queries

    def Pairs(
        self, plant_context, max_distance: float, limit: int | None = None
    ) -> list[ClearancePair]:
        """The (robot, forbidden) pairs with φ ≤ max_distance (m), closest first.

        The robot geometry's poses come from the plant's body poses (its kinematics, already
        computed on a control tick); SceneGraph's QueryObject is evaluated only when a pair
        needs SceneGraph's own distance (or on the first call, for the shapes) — updating it
        moves every dynamic geometry of the scene, a phantom's pieces on their welded body
        included (~90 µs a tick for the sinus phantom).

        Args:
            plant_context: The plant's context at the configuration of interest, within a
                context of the Diagram that holds the plant and its SceneGraph.
            max_distance: The largest φ reported (m).
            limit: Report at most this many (the closest); None for all.
        """
        query = _LazyQuery(self.plant, plant_context)
        if not self._ready:
            self._Build(query())
        blocks = []  # closed-form results, as arrays (see _Block)
        found = []  # SceneGraph's, as ClearancePair
        poses = []
        for r in self.robot:
            X_WB = self.plant.EvalBodyPoseInWorld(plant_context, r.body_object)
            poses.append((X_WB @ r.X_BG).GetAsMatrix34())
        ends = np.array([X @ r.ends_G for r, X in zip(self.robot, poses)])  # (R, 3, 2)
        A, B = ends[:, :, 0], ends[:, :, 1]
        if not math.isfinite(float(A.sum() + B.sum())):
            # Never into SceneGraph: FCL's tree can crash on non-finite poses.
            raise FixtureError("the robot's pose is not finite (its joint positions?)")
        candidates = self._Candidates(query, A, B, max_distance)
        for j, (robot, X, (fixed, moving)) in enumerate(zip(self.robot, poses, candidates)):
            R, p = X[:, :3], X[:, 3]
            if self.narrowphase == "exact" and robot.exact:
                fixed = self._Exact(j, R, p, A[j], B[j], fixed, max_distance, blocks)
            elif len(fixed):
                # SceneGraph has no half-space distance but to spheres: the bounding capsule's.
                fixed = self._HalfSpaces(j, R, p, A[j], B[j], fixed, max_distance, blocks)
            for forbidden in list(fixed) + moving:
                pair = self._SceneGraph(query(), robot, R, p, forbidden)
                if pair.distance <= max_distance:
                    found.append(pair)
        if blocks:
            found += self._Select(blocks, max_distance, limit)
        found.sort(key=lambda pair: pair.distance)
        return found if limit is None else found[:limit]

    def _Select(self, blocks, max_distance, limit) -> list:
        """The closed-form pairs within max_distance, closest first, each once (neighbouring
        pieces that share an edge or a vertex give the same pair twice), at most ``limit``."""
        phi = np.concatenate([b[0] for b in blocks])
        order = np.argsort(phi, kind="stable")
        order = order[phi[order] <= max_distance]
        if not len(order):
            return []
        p_WR = np.concatenate([b[1] for b in blocks])
        robot = np.concatenate([np.full(len(b[0]), b[5]) for b in blocks])
        # Duplicates sort next to each other: the same φ, robot and witness.
        same = (
            (np.diff(phi[order]) < 1e-12)
            & (np.diff(robot[order]) == 0)
            & (np.abs(np.diff(p_WR[order], axis=0)).max(axis=1) < 1e-10)
        )
        order = order[np.r_[True, ~same]]
        if limit is not None:
            order = order[:limit]
        p_WF = np.concatenate([b[2] for b in blocks])
        n = np.concatenate([b[3] for b in blocks])
        p_BR = np.concatenate([b[4] for b in blocks])
        index = np.concatenate([b[6] for b in blocks])
        feature = np.concatenate([b[7] for b in blocks])
        out = []
        for k in order:
            r = self.robot[robot[k]]
            i = index[k]
            code = int(feature[k])
            out.append(
                ClearancePair(
                    float(phi[k]),
                    p_WR[k],
                    p_WF[k],
                    n[k],
                    p_BR[k],
                    r.body,
                    self.fixed_bodies[i],
                    None,
                    r.gid,
                    self.fixed_ids[i],
                    True,
                    _FEATURES[code] if code < 3 else f"edge_{code - 3}",
                )
            )
        return out

    def _Candidates(self, query, A, B, max_distance) -> list:
        """For each robot geometry j (its capsule's ends A[j], B[j] in world): (fixed geometry
        indices, moving geometry ids) that may be within max_distance."""
        if self.broadphase == "scene_graph":
            pairs = query().ComputeSignedDistancePairwiseClosestPoints(
                max_distance + _PAIRWISE_SLACK
            )
            return [self._PairwiseCandidates(pairs, robot) for robot in self.robot]
        per_robot = [np.zeros(0, dtype=int)] * len(self.robot)
        if self.fixed_ids:
            per_robot = self._NearReused(A, B, max_distance)
        out = []
        for robot, fixed in zip(self.robot, per_robot):
            moving = [m[0] for m in self.moving]
            if self.filtered:
                fixed = np.array(
                    [i for i in fixed if (robot.gid, self.fixed_ids[i]) not in self.filtered],
                    dtype=int,
                )
                moving = [g for g in moving if (robot.gid, g) not in self.filtered]
            out.append((fixed, moving))
        return out

    def _NearReused(self, A, B, max_distance) -> list:
        """:meth:`_Near`'s answer for the capsules [A[j], B[j]], from the last one computed while
        no capsule end has moved farther than its extra reach (:data:`BROADPHASE_SKIN`): a
        pair within ``max_distance`` now was within ``max_distance`` + that move then."""
        if self._near is not None:
            A0, B0, reach, near = self._near
            moved = max(_LargestNorm(A - A0), _LargestNorm(B - B0))
            if max_distance + moved <= reach:
                return near
        reach = max_distance + BROADPHASE_SKIN
        near = self._Near(A, B, self.radii, reach)
        self._near = (A.copy(), B.copy(), reach, near)
        return near

    def _Near(self, A, B, rho, max_distance) -> list:
        """For each robot capsule j ([A[j], B[j]] ⊕ ρ[j], world, m): the indices of the fixed
        geometry that may lie within max_distance of it.

        Only the part of a segment inside a geometry's bounding sphere grown by
        max_distance + ρ can be that close to it, so the segment is first clipped to that ball
        (none left: too far); the clipped part's heights over the geometry's face planes then
        bound its distance from below — far tighter than the whole segment's when a long shaft
        passes small pieces at a slant.
        """
        d = B - A  # (R, 3)
        dd = np.maximum(np.einsum("ri,ri->r", d, d), 1e-30)[:, None]
        r = A[:, None, :] - self.bound_centres[None, :, :]  # (R, G, 3)
        half_b = np.einsum("rgi,ri->rg", r, d)
        reach = self.bound_radii[None, :] + (max_distance + rho)[:, None]
        disc = half_b * half_b - dd * (np.einsum("rgi,rgi->rg", r, r) - reach * reach)
        root = np.sqrt(np.maximum(disc, 0.0))
        t0 = np.clip((-half_b - root) / dd, 0.0, 1.0)
        t1 = np.clip((-half_b + root) / dd, 0.0, 1.0)
        j, g = np.nonzero((disc >= 0.0) & (t0 <= t1))
        if len(g):
            n = self.bound_normals[g]  # (M, P, 3)
            h0 = np.einsum("mpi,mi->mp", n, A[j] + t0[j, g, None] * d[j])
            h1 = np.einsum("mpi,mi->mp", n, B[j] - (1.0 - t1[j, g, None]) * d[j])
            planes = (np.minimum(h0, h1) - self.bound_offsets[g]).max(axis=1)
            keep = planes <= max_distance + rho[j]
            j, g = j[keep], g[keep]
        return [g[j == k] for k in range(len(A))]

    def _PairwiseCandidates(self, pairs, robot):
        """(fixed indices, moving ids) of ``robot``'s forbidden partners among SceneGraph's
        pairwise ``pairs``."""
        fixed, moving = [], []
        r = robot.gid.get_value()
        for pair in pairs:
            a, b = pair.id_A.get_value(), pair.id_B.get_value()
            other = pair.id_B if a == r else pair.id_A if b == r else None
            if other is None or other.get_value() not in self._forbidden_values:
                continue
            index = self.fixed_index.get(other.get_value())
            if index is None:
                moving.append(other)
            else:
                fixed.append(index)
        return np.array(fixed, dtype=int), moving

    def _Batch(self, j, index) -> "_CandidateBatch":
        """Robot geometry j's polytope candidates at ``index``, batched — its last entry again
        while they are the same (the broadphase keeps them for many ticks)."""
        cached = self._batches.get(j)
        if cached is not None and np.array_equal(cached.index, index):
            return cached
        self._batches[j] = entry = _CandidateBatch(index, self.polytopes.Take(self.slot[index]))
        return entry

    def _Exact(self, j, R, p, a, b, fixed, max_distance, blocks) -> list:
        """Closed-form distances of robot geometry j to the ``fixed`` candidates (appended to
        ``blocks``); returns the indices left for SceneGraph."""
        robot = self.robot[j]
        left = []
        if self._polytopes_only:  # the common case: no per-kind sorting
            poly, others = fixed, ()
        else:
            kinds = self.fixed_kind[fixed]
            poly = fixed[kinds == "polytope"]
            others = fixed[kinds != "polytope"]
        rho = robot.radius
        candidates = self._Batch(j, poly) if len(poly) else None
        if candidates is not None and not candidates.AllFarther(a, b, max_distance + rho):
            batch = candidates.batch
            c = SegmentPolytopes(a, b, batch)
            bad = c.intersects | (c.distance <= 0.0)
            candidates.Measured(a, b, -math.inf if bad.any() else float(c.distance.min()))
            left.extend(poly[bad])
            # The closest pair; for a capsule also each end's and each corner edge's, so that
            # the segment cannot pivot about one of them into another (see SegmentPolytopes).
            if robot.segment:
                d = np.concatenate((c.distance[:, None], c.end_distance, c.edge_distance), 1)
                ends = np.broadcast_to(np.array((a, b)), c.end_y.shape)
                X = np.concatenate((c.x[:, None], ends, c.edge_x), axis=1)
                Y = np.concatenate((c.y[:, None], c.end_y, c.edge_y), axis=1)
                near = ~bad[:, None] & (d - rho <= max_distance)
                near[:, 3:] &= batch.edge_sharp
            else:
                d, X, Y = c.distance[:, None], c.x[:, None], c.y[:, None]
                near = ~bad[:, None] & (d - rho <= max_distance)
            k, f = np.nonzero(near)
            if len(k):
                self._Block(j, R, p, poly[k], d[k, f], X[k, f], Y[k, f], 0.0, None, f, blocks)
        for i in others:
            kind = self.fixed_kind[i]
            if kind == "halfspace":
                self._HalfSpaces(j, R, p, a, b, [i], max_distance, blocks)
                continue
            if kind == "other":
                left.append(i)
                continue
            if kind == "capsule":
                self._Capsule(j, a, b, R, p, i, max_distance, blocks, left)
                continue
            centre, radius = self.spheres[self.slot[i]]
            x = SegmentPoints(a, b, centre[None, :])
            d = np.linalg.norm(x - centre, axis=1)
            if d[0] <= 0.0:
                left.append(i)
            elif d[0] - rho - radius <= max_distance:
                self._Block(j, R, p, [i], d, x, centre[None, :], radius, None, [0], blocks)
        return left

    def _Capsule(self, j, a, b, R, p, i, max_distance, blocks, left) -> None:
        """Closed-form pairs of robot geometry j with the capsule i (to ``blocks``; to
        ``left`` if the cores touch)."""
        robot = self.robot[j]
        c0, c1, radius = self.capsules[self.slot[i]]
        x, y = ClosestSegmentSegment(a, b, c0, c1)
        if float(np.linalg.norm(x - y)) <= 0.0:
            left.append(i)
            return
        # The closest pair, and each end's (two capsules side by side).
        X = np.array([x, a, b]) if robot.segment else x[None, :]
        Y = np.vstack((y[None, :], SegmentPoints(c0, c1, X[1:])))
        d = np.linalg.norm(X - Y, axis=1)
        near = np.flatnonzero((d > 0.0) & (d - robot.radius - radius <= max_distance))
        if len(near):
            index = [i] * len(near)
            self._Block(j, R, p, index, d[near], X[near], Y[near], radius, None, near, blocks)

    def _HalfSpaces(self, j, R, p, a, b, fixed, max_distance, blocks) -> list:
        """Closed-form distances of robot geometry j's bounding capsule to the half-spaces
        among ``fixed`` (exact for a capsule or sphere, conservative for other robot shapes);
        returns the other indices."""
        robot = self.robot[j]
        rest = []
        for i in fixed:
            if self.fixed_kind[i] != "halfspace":
                rest.append(i)
                continue
            n, c = self.halfspaces[self.slot[i]]
            # Both ends: the segment's distance is the smaller end's.
            X = np.array([a, b]) if robot.segment else a[None, :]
            h = X @ n - c
            near = np.flatnonzero(h - robot.radius <= max_distance)
            if len(near):
                Y = X - h[:, None] * n
                codes = near + 1 if robot.segment else np.zeros(len(near), dtype=int)
                index = [i] * len(near)
                self._Block(j, R, p, index, h[near], X[near], Y[near], 0.0, n, codes, blocks)
        return rest

    def _Block(self, j, R, p, indices, d, x, y, radius, normal, features, blocks) -> None:
        """Appends the pairs of robot geometry j whose cores x (its axis) and y (the forbidden
        core) are d apart (arrays, one row each). ``features`` codes each: 0 closest, 1 end_a,
        2 end_b, 3 + k edge k."""
        robot = self.robot[j]
        n = (x - y) / d[:, None] if normal is None else np.broadcast_to(normal, x.shape)
        p_WR = x - robot.radius * n
        p_WF = y + radius * n
        p_BR = (p_WR - p) @ (robot.R_BG @ R.T).T + robot.p_BG  # R_BG R_GW (p_WR − p_WG) + p_BG
        blocks.append(
            (
                d - robot.radius - radius,
                p_WR,
                p_WF,
                n,
                p_BR,
                j,
                np.asarray(indices, dtype=int),
                np.asarray(features, dtype=int),
            )
        )

    def _SceneGraph(self, query_object, robot, R, p, forbidden) -> ClearancePair:
        """A pair from SceneGraph's ComputeSignedDistancePairClosestPoints."""
        if isinstance(forbidden, (int, np.integer)):
            forbidden = self.fixed_ids[forbidden]
        pair = query_object.ComputeSignedDistancePairClosestPoints(robot.gid, forbidden)
        robot_is_a = pair.id_A == robot.gid
        p_GR = pair.p_ACa if robot_is_a else pair.p_BCb
        p_FC = pair.p_BCb if robot_is_a else pair.p_ACa
        n = np.asarray(pair.nhat_BA_W, dtype=float)
        if not robot_is_a:
            n = -n
        moving = self._moving_frames.get(forbidden.get_value())
        if moving is None:
            body, p_BF = self.fixed_bodies[self.fixed_index[forbidden.get_value()]], None
        else:
            body, p_BF = moving[1], moving[2] @ p_FC
        return ClearancePair(
            float(pair.distance),
            R @ p_GR + p,
            query_object.GetPoseInWorld(forbidden) @ p_FC,
            n,
            robot.R_BG @ p_GR + robot.p_BG,
            robot.body,
            body,
            p_BF,
            robot.gid,
            forbidden,
            False,
            "closest",
        )

    def Name(self, geometry_id) -> str:
        """The geometry's name (after the first query)."""
        return self.names.get(geometry_id, str(geometry_id))
