"""Reference curves for path following (§22.4.1): a b-spline through digitised sample points.

:class:`PathCurve` interpolates sample points with a 5th-degree b-spline (scipy's
``make_interp_spline`` for the coefficients, held and evaluated as Drake's
``BsplineTrajectory``), parameterised by the samples' cumulative chord length u (m). It gives
points, unit tangents, arc length and the closest point to a position — locally from a guess
on the control tick, globally (and vectorised) for metrics.

Line sources for :class:`~vf_drake.fixtures.move_along_line.MoveAlongLine` (``line_at(p_WF) ->
(L0_W, d_W)``): :class:`CurveLine` is the tangent line at the closest point of the curve,
tracked from tick to tick (the paper's C₁ for the tool tip); :class:`ShiftedCurveLine` is that
same tangent line translated by a fixed offset — the paper's C₂, a translation of C₁ above the
plane, whose point x_p,s^cl is the projection of the tip's closest point x_p,t^cl on C₂.
"""

import itertools
import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import BsplineBasis
from pydrake.trajectories import BsplineTrajectory
from scipy.interpolate import make_interp_spline

from vf_drake.checks import finite_positive, finite_vector
from vf_drake.errors import FixtureError

#: Spacing (m of the chord-length parameter) of the table used to seed closest-point searches
#: and to integrate the arc length.
TABLE_SPACING = 5e-5

#: The longest path (m): its table holds one entry per TABLE_SPACING (a 1000 km path, vertices
#: typed in mm say, would take hundreds of GB).
MAX_PATH_LENGTH = 10.0

#: The most samples a polyline may be cut into (a 0.1 µm sample spacing, say).
MAX_PATH_SAMPLES = 100_000

#: Half-width (table entries) of the local closest-point search around the last answer: ±2 mm.
LOCAL_WINDOW = 40

#: A local answer farther than this from the position (m) is checked against the whole curve.
_JUMP_DISTANCE = LOCAL_WINDOW * TABLE_SPACING

#: The local search keeps to the stretch it follows (the nearest table entry downhill from the
#: last answer) unless another stretch in its window is this much nearer (m): where a
#: hairpin's legs come closer than the table's spacing, the window's nearest entry could lie
#: on the other leg, and the tracked point had jumped across, skipping the apex.
_CONTINUITY_MARGIN = 2 * TABLE_SPACING

#: Gauss–Legendre nodes and weights on [0, 1] for the arc-length integral of each table step.
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)
_GAUSS_X = 0.5 * (_GAUSS_X + 1.0)
_GAUSS_W = 0.5 * _GAUSS_W


@dataclass
class ClosestPoint:
    """The point of a curve closest to a position.

    Attributes:
        parameter: u of the point (m of chord length).
        index: The table entry the search started from (for the next local search).
        point: c(u) in world (m), shape (3,).
        tangent: The unit tangent c'(u)/|c'(u)|, shape (3,).
        distance: |p − c(u)| (m).
    """

    parameter: float
    index: int
    point: np.ndarray
    tangent: np.ndarray
    distance: float


def polyline_samples(vertices, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Evenly spaced sample points on connected line segments, as a digitiser would take them.

    Every vertex is a sample; each segment is split into ⌈length / spacing⌉ equal parts.

    Args:
        vertices: The segments' end points (m), shape (k, 2) or (k, 3), k ≥ 2; 2-D points get
            z = 0.
        spacing: The largest distance between two samples (m), > 0.

    Returns:
        (samples, vertex_indices): samples shape (m, 3); the sample index of each vertex,
        shape (k,).
    """
    V = np.asarray(vertices, dtype=float)
    if V.ndim != 2 or V.shape[1] not in (2, 3) or len(V) < 2:
        raise FixtureError(f"vertices must be 2 or more points of 2 or 3 numbers; got {V!r}")
    if not np.all(np.isfinite(V)):
        raise FixtureError("vertices must be finite")
    if V.shape[1] == 2:
        V = np.column_stack((V, np.zeros(len(V))))
    finite_positive(spacing, "the sample spacing", "m")
    lengths = np.linalg.norm(np.diff(V, axis=0), axis=1)
    if np.any(lengths < 1e-9):
        i = int(np.argmax(lengths < 1e-9))
        raise FixtureError(f"vertices {i} and {i + 1} coincide")
    _check_length(float(lengths.sum()))
    counts = [length / spacing for length in lengths.tolist()]
    # A subnormal spacing makes the count infinite, which no int holds.
    parts = [math.ceil(c - 1e-9) for c in counts] if math.isfinite(sum(counts)) else None
    total = 1 + sum(parts) if parts is not None else math.inf
    if total > MAX_PATH_SAMPLES:
        raise FixtureError(
            f"a sample spacing of {spacing:g} m cuts the {lengths.sum():.4g} m path into "
            f"{total if parts is not None else 'infinitely many'} samples, more than "
            f"{MAX_PATH_SAMPLES}"
        )
    samples = [V[0]]
    indices = [0]
    for (a, b), count in zip(itertools.pairwise(V), parts):
        samples += [a + (b - a) * (j / count) for j in range(1, count + 1)]
        indices.append(len(samples) - 1)
    return np.array(samples), np.array(indices)


def _check_length(length: float) -> None:
    if length > MAX_PATH_LENGTH:
        raise FixtureError(
            f"the path is {length:.4g} m long, more than {MAX_PATH_LENGTH:g} m (are its points "
            "in metres?)"
        )


def turn_angles(vertices) -> np.ndarray:
    """The turn angle (rad) at each interior vertex of a polyline, shape (k − 2,).

    0 is straight on, π a full reversal.
    """
    V = np.asarray(vertices, dtype=float)
    d = np.diff(V, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.arccos(np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0))


class PathCurve:
    """A b-spline curve interpolating sample points, with closest points and arc length.

    Args:
        samples_W: The digitised points (m), in world, in order along the path, shape (m, 3);
            m ≥ degree + 1, consecutive points distinct.
        degree: The spline's degree (5 in the paper).

    Attributes:
        trajectory: The Drake ``BsplineTrajectory`` c(u) (u in m of chord length).
        samples_W: The sample points, shape (m, 3).
        sample_parameters: u of each sample, shape (m,); c(u_i) = samples_W[i].
        length: The curve's arc length (m).
    """

    def __init__(self, samples_W, *, degree: int = 5):
        P = np.asarray(samples_W, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or not np.all(np.isfinite(P)):
            raise FixtureError("a path's samples must be finite 3-D points, shape (m, 3)")
        if not (isinstance(degree, int) and degree >= 1):
            raise FixtureError(f"the spline degree must be an integer ≥ 1; got {degree!r}")
        if len(P) < degree + 1:
            raise FixtureError(
                f"a degree-{degree} b-spline needs at least {degree + 1} sample points; "
                f"got {len(P)}"
            )
        chords = np.linalg.norm(np.diff(P, axis=0), axis=1)
        if np.any(chords < 1e-9):
            i = int(np.argmax(chords < 1e-9))
            raise FixtureError(f"samples {i} and {i + 1} coincide")
        u = np.r_[0.0, np.cumsum(chords)]
        _check_length(float(u[-1]))
        spline = make_interp_spline(u, P, k=degree)
        basis = BsplineBasis(degree + 1, spline.t)
        self.trajectory = BsplineTrajectory(basis, [c.reshape(3, 1) for c in spline.c])
        self._d1 = self.trajectory.MakeDerivative(1)
        self._d2 = self.trajectory.MakeDerivative(2)
        self.samples_W = P
        self.sample_parameters = u
        self.degree = degree
        self.start = 0.0
        self.end = float(u[-1])

        count = max(math.ceil(self.end / TABLE_SPACING), 2)
        self._table_u = np.linspace(0.0, self.end, count + 1)
        self._table_p = self.trajectory.vector_values(self._table_u).T.copy()
        step = np.diff(self._table_u)
        nodes = (self._table_u[:-1, None] + step[:, None] * _GAUSS_X[None, :]).ravel()
        speed = np.linalg.norm(self._d1.vector_values(nodes), axis=0).reshape(-1, 4)
        if np.min(speed) < 1e-3:
            k = int(np.argmin(speed.min(axis=1)))
            raise FixtureError(
                f"the spline through the samples nearly stops (a cusp) near "
                f"{np.round(self._table_p[k] * 1e3, 3).tolist()} mm; space the samples evenly"
            )
        self._table_arc = np.r_[0.0, np.cumsum(step * (speed @ _GAUSS_W))]
        self.length = float(self._table_arc[-1])

    # ---------------------------------------------------------------- evaluation

    def point(self, u: float) -> np.ndarray:
        """c(u) in world (m), shape (3,); u is clamped to the curve."""
        return self.trajectory.value(min(max(u, self.start), self.end))[:, 0]

    def tangent(self, u: float) -> np.ndarray:
        """The unit tangent at u, shape (3,)."""
        d = self._d1.value(min(max(u, self.start), self.end))[:, 0]
        return d / math.sqrt(float(d @ d))

    def points(self, u) -> np.ndarray:
        """c(u) for many parameters, shape (k, 3)."""
        u = np.clip(np.asarray(u, dtype=float).reshape(-1), self.start, self.end)
        return self.trajectory.vector_values(u).T

    def tangents(self, u) -> np.ndarray:
        """Unit tangents for many parameters, shape (k, 3)."""
        u = np.clip(np.asarray(u, dtype=float).reshape(-1), self.start, self.end)
        d = self._d1.vector_values(u).T
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def turning_rates(self, u) -> np.ndarray:
        """How fast the tangent turns between consecutive parameters: the angle between the
        unit tangents at u[i] and u[i+1] over the arc length between them (1/m), shape (k−1,).

        The curvature averaged over each step, so that a turn narrower than the steps is not
        missed between them, and a degree-1 path's corners (where c'' is zero on either side
        and the tangent jumps) turn at θ/Δs.
        """
        u = np.asarray(u, dtype=float).reshape(-1)
        t = self.tangents(u)
        angles = np.arctan2(
            np.linalg.norm(np.cross(t[:-1], t[1:]), axis=1), np.einsum("ij,ij->i", t[:-1], t[1:])
        )
        return angles / np.diff(self.arc_length(u))

    def arc_length(self, u):
        """Arc length from the start to u (m); scalar or array like u."""
        return np.interp(u, self._table_u, self._table_arc)

    def remaining(self, u: float) -> float:
        """Arc length from u to the curve's end (m), ≥ 0."""
        return max(self.length - float(np.interp(u, self._table_u, self._table_arc)), 0.0)

    def parameter_at(self, arc_length):
        """The parameter u at an arc length (m) from the start; scalar or array."""
        return np.interp(arc_length, self._table_arc, self._table_u)

    def polyline(self, spacing: float = 2e-4) -> np.ndarray:
        """Points along the curve about ``spacing`` (m) apart, for drawing, shape (k, 3)."""
        count = max(math.ceil(self.length / spacing), 2)
        return self.points(self.parameter_at(np.linspace(0.0, self.length, count + 1)))

    # ------------------------------------------------------------- closest point

    def closest(self, p_W: np.ndarray, guess: int | None = None) -> ClosestPoint:
        """The point of the curve closest to p_W.

        With ``guess`` (a :attr:`ClosestPoint.index` from the last call) the search looks
        ±2 mm along the curve around it, keeping to the stretch it follows (the table's
        distance downhill from ``guess``) unless another is :data:`_CONTINUITY_MARGIN` nearer,
        and falls back to the whole curve on a jump (when the best point lies on the window's
        edge, or is more than 2 mm away), still keeping to the stretch followed unless another
        is that much nearer. Without ``guess``, the whole curve.

        Args:
            p_W: The position (m), shape (3,).
            guess: A table index to search around, or None.
        """
        P = self._table_p
        count = len(P)
        i = None
        if guess is not None:
            lo = max(int(guess) - LOCAL_WINDOW, 0)
            hi = min(int(guess) + LOCAL_WINDOW + 1, count)
            r = P[lo:hi] - p_W
            d2 = np.einsum("ij,ij->i", r, r)
            k = int(np.argmin(d2))
            k = _followed(d2, int(guess) - lo, k)
            i = lo + k
            edge = (k == 0 and lo > 0) or (k == hi - lo - 1 and hi < count)
            if edge or d2[k] > _JUMP_DISTANCE**2:
                i = None
        if i is None:
            r = P - p_W
            d2 = np.einsum("ij,ij->i", r, r)
            i = int(np.argmin(d2))
            if guess is not None:  # a long step: still the stretch followed, if about as near
                i = _followed(d2, int(guess), i)
        u, c, d = self._refine(p_W, i)
        r = p_W - c
        return ClosestPoint(u, i, c, d / math.sqrt(float(d @ d)), math.sqrt(float(r @ r)))

    def _refine(self, p_W, i: int):
        """Minimises |c(u) − p|² on the table steps either side of entry i.

        Starts from the projection on the nearer table chord, then safeguarded Newton steps
        (bisection where the curvature centre is near, so Newton would leave the bracket).
        Returns (u, c(u), c'(u)).
        """
        U, P = self._table_u, self._table_p
        last = len(U) - 1
        a = U[max(i - 1, 0)]
        b = U[min(i + 1, last)]
        u = U[i]
        # Start on the chord (i−1, i) or (i, i+1) that p projects inside.
        for j in (i, i - 1):
            if 0 <= j < last:
                chord = P[j + 1] - P[j]
                t = float((p_W - P[j]) @ chord) / float(chord @ chord)
                if 0.0 <= t <= 1.0:
                    u = U[j] + t * (U[j + 1] - U[j])
                    break
        value, d1v, d2v = self.trajectory.value, self._d1.value, self._d2.value
        for _ in range(12):
            c = value(u)[:, 0]
            d1 = d1v(u)[:, 0]
            r = c - p_W
            f = float(r @ d1)  # half the derivative of |c(u) − p|²
            if f < 0.0:
                a = u
            else:
                b = u
            slope = float(d1 @ d1) + float(r @ d2v(u)[:, 0])
            step = u - f / slope if slope > 0.0 else math.nan
            new = step if a <= step <= b else 0.5 * (a + b)
            if abs(new - u) < 1e-10:  # 0.1 nm of chord length
                return u, c, d1
            u = new
        return u, value(u)[:, 0], d1v(u)[:, 0]

    def closest_parameters(self, positions_W) -> np.ndarray:
        """The parameter of the closest curve point to each position (global), shape (k,).

        Vectorised for metrics: the nearest table entry, then Newton steps kept within the
        table step either side of it.

        Args:
            positions_W: Positions (m), shape (k, 3).
        """
        X = np.asarray(positions_W, dtype=float).reshape(-1, 3)
        P = self._table_p
        U = self._table_u
        nearest = np.empty(len(X), dtype=int)
        P2 = np.einsum("ij,ij->i", P, P)
        chunk = max(1, 4_000_000 // len(P))
        for start in range(0, len(X), chunk):
            x = X[start : start + chunk]
            d2 = P2[None, :] - 2.0 * x @ P.T
            nearest[start : start + chunk] = np.argmin(d2, axis=1)
        a = U[np.maximum(nearest - 1, 0)]
        b = U[np.minimum(nearest + 1, len(U) - 1)]
        u = U[nearest].copy()
        for _ in range(8):
            r = self.trajectory.vector_values(u).T - X
            d1 = self._d1.vector_values(u).T
            d2 = self._d2.vector_values(u).T
            f = np.einsum("ij,ij->i", r, d1)
            slope = np.einsum("ij,ij->i", d1, d1) + np.einsum("ij,ij->i", r, d2)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.where(slope > 0.0, u - f / slope, np.where(f < 0.0, b, a))
            u = np.clip(step, a, b)
        # Keep the table entry wherever the steps did not improve on it.
        r_u = self.trajectory.vector_values(u).T - X
        r_i = P[nearest] - X
        worse = np.einsum("ij,ij->i", r_u, r_u) > np.einsum("ij,ij->i", r_i, r_i)
        u[worse] = U[nearest[worse]]
        return u

    def distances(self, positions_W) -> np.ndarray:
        """The distance from each position to the curve (m), shape (k,)."""
        X = np.asarray(positions_W, dtype=float).reshape(-1, 3)
        return np.linalg.norm(self.points(self.closest_parameters(X)) - X, axis=1)

    def tracked_parameters(self, positions_W) -> np.ndarray:
        """The parameter of the closest curve point to each position, tracked from one to
        the next as the control tick tracks it (:class:`CurveLine`), shape (k,).

        Where the curve passes near itself (a crossing, a U-turn's legs, a loop's end by its
        start) the globally closest point may lie on a stretch the frame has not reached; the
        tracked one stays on the stretch it follows.

        Args:
            positions_W: A frame's positions in order (m), shape (k, 3).
        """
        X = np.asarray(positions_W, dtype=float).reshape(-1, 3)
        line = CurveLine(self)
        return np.array([line.closest(x).parameter for x in X])


def _followed(d2: np.ndarray, guess: int, nearest: int) -> int:
    """The entry of squared distances ``d2`` to keep: the local minimum downhill from
    ``guess`` (the stretch followed), unless ``nearest`` is :data:`_CONTINUITY_MARGIN` nearer."""
    followed = _downhill(d2, guess)
    if math.sqrt(float(d2[followed])) <= math.sqrt(float(d2[nearest])) + _CONTINUITY_MARGIN:
        return followed
    return nearest


def _downhill(d2: np.ndarray, k: int) -> int:
    """The index of the local minimum of ``d2`` reached from ``k`` by going downhill."""
    last = len(d2) - 1
    if k < last and d2[k + 1] < d2[k]:
        rising = np.flatnonzero(np.diff(d2[k:]) >= 0.0)
        return k + int(rising[0]) if len(rising) else last
    if k > 0 and d2[k - 1] < d2[k]:
        rising = np.flatnonzero(np.diff(d2[k::-1]) >= 0.0)
        return k - int(rising[0]) if len(rising) else 0
    return k


def departure_from_polyline(curve: PathCurve, vertices_W, spacing: float = 2e-5):
    """How far the curve departs from the polyline through ``vertices_W``: a b-spline through
    samples on straight segments overshoots at their corners, the more so with sparse samples.

    Args:
        curve: The :class:`PathCurve`.
        vertices_W: The polyline's vertices in world (m), shape (k, 3), k ≥ 2.
        spacing: The arc length (m) between the curve points measured (at most 200 000).

    Returns:
        (distance, p_W): the largest distance (m) of a curve point from the polyline, and that
        curve point (m), shape (3,).
    """
    count = min(max(math.ceil(curve.length / spacing), 2), 200_000)
    P = curve.points(curve.parameter_at(np.linspace(0.0, curve.length, count + 1)))
    V = np.asarray(vertices_W, dtype=float).reshape(-1, 3)
    nearest = np.full(len(P), np.inf)
    for a, b in itertools.pairwise(V):  # a few segments, each against every point at once
        ab = b - a
        t = np.clip((P - a) @ ab / float(ab @ ab), 0.0, 1.0)
        nearest = np.minimum(nearest, np.linalg.norm(P - a - t[:, None] * ab, axis=1))
    k = int(np.argmax(nearest))
    return float(nearest[k]), P[k]


class CurveLine:
    """The tangent line at the closest curve point, for ``MoveAlongLine`` (the paper's C₁).

    Each call searches locally from the previous answer (a frame follows the curve
    continuously), falling back to the whole curve on a jump; the first, from the curve's
    start (a frame follows a path from its start: a loop's end, there too, is not where it is).

    Args:
        curve: The :class:`PathCurve`.

    Attributes:
        last: The latest :class:`ClosestPoint` (the curve's start before the first call).
    """

    def __init__(self, curve: PathCurve):
        self.curve = curve
        self.reset()

    def reset(self) -> None:
        """Forgets the tracked point: the next call searches from the curve's start."""
        c = self.curve
        self.last = ClosestPoint(c.start, 0, c.point(c.start), c.tangent(c.start), math.nan)

    def closest(self, p_WF: np.ndarray) -> ClosestPoint:
        """Updates and returns :attr:`last` for the position p_WF (m), shape (3,)."""
        self.last = self.curve.closest(p_WF, self.last.index)
        return self.last

    def line_at(self, p_WF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x^cl, d̂): the closest point to p_WF (m) and the unit tangent there."""
        c = self.closest(p_WF)
        return c.point, c.tangent


class ShiftedCurveLine:
    """The tangent line of another source's latest closest point, translated (the paper's C₂).

    For the shaft point: C₂ = C₁ + offset, and its line passes through x_p,t^cl + offset —
    the projection of the tip's closest point on C₂ — along the tip's tangent. It reads
    ``source.last``, so the fixture on ``source`` must be evaluated first in each tick (list
    it first); the position given to :meth:`line_at` is not used.

    Args:
        source: The tip's :class:`CurveLine`.
        offset_W: The translation from C₁ to C₂ in world (m), shape (3,).
    """

    def __init__(self, source: CurveLine, offset_W):
        offset = finite_vector(offset_W, "the offset of C2")
        self.source = source
        self.offset_W = offset

    def line_at(self, p_WF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x^cl_t + offset, d̂ at x^cl_t), from the source's latest closest point."""
        c = self.source.last
        return c.point + self.offset_W, c.tangent
