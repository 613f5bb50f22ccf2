"""Polyhedral approximations of the norm balls of §22.3 (eq. 22.8, 22.14, 22.17).

A polyhedral ball of radius ε is ``{e : F e ≤ ε}`` for a matrix F of unit facet normals (one per
row). Its faces are tangent to the ball of radius ε, so the ball is inscribed and the polyhedron
contains points up to :func:`circumradius` · ε from the centre.
"""

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from vf_drake.errors import FixtureError

#: The most facets a polyhedral ball may have: far past any approximation in use (the bench
#: goes to 256 rows), and small enough that its matrices stay small (n×m = 10⁵ × 10⁵ asked for
#: 75 GiB).
MAX_FACETS = 4096


def _check_count(count: int, what: str) -> None:
    if count > MAX_FACETS:
        raise FixtureError(f"{what} makes {count} facets, more than {MAX_FACETS}")


def sphere_facets(n: int, m: int) -> np.ndarray:
    """Returns the paper's n×m facet normals of the sphere (eq. 22.8), shape (k, 3).

    Row (i, j) is [cos α_i cos β_j, cos α_i sin β_j, sin α_i] with α_i = 2πi/n, β_j = 2πj/m.
    Because α runs over a full turn, rows repeat (for even n, half of them); repeats bound
    nothing and are dropped, so k ≤ n·m. Raises ``FixtureError`` if the polyhedron is unbounded
    (e.g. n = 2, or n = 4 with m = 2); 3×3 is the smallest bounded one, as the paper notes.
    """
    if n < 1 or m < 1:
        raise FixtureError(f"sphere facets need n ≥ 1 and m ≥ 1; got n={n}, m={m}")
    _check_count(n * m, f"the paper's sphere polyhedron with n={n}, m={m}")
    alpha = 2.0 * math.pi * np.arange(n) / n
    beta = 2.0 * math.pi * np.arange(m) / m
    A, B = np.meshgrid(alpha, beta, indexing="ij")
    F = np.stack([np.cos(A) * np.cos(B), np.cos(A) * np.sin(B), np.sin(A)], axis=-1).reshape(-1, 3)
    F = _unique_rows(F)
    if not is_bounded(F):
        raise FixtureError(
            f"the paper's sphere polyhedron with n={n}, m={m} is unbounded "
            f"({len(F)} distinct facets); use n ≥ 3 and m ≥ 3, e.g. n=3, m=3 or n=5, m=8"
        )
    return F


def circle_facets(n: int) -> np.ndarray:
    """Returns the paper's n-gon facet normals of the circle (eq. 22.14, 22.17), shape (n, 2).

    Row i is [cos α_i, sin α_i] with α_i = 2πi/n; n ≥ 3 for a bounded polygon.
    """
    if n < 3:
        raise FixtureError(f"a bounded polygon needs n ≥ 3 facets; got n={n}")
    _check_count(n, f"the {n}-gon")
    alpha = 2.0 * math.pi * np.arange(n) / n
    return np.column_stack((np.cos(alpha), np.sin(alpha)))


def spread_sphere_facets(k: int) -> np.ndarray:
    """Returns k facet normals spread evenly over the sphere (a Fibonacci lattice), shape (k, 3).

    Not in the paper: a polyhedral ball with exactly k facets, for benchmarks that need a given
    number of constraint rows. k ≥ 4.
    """
    if k < 4:
        raise FixtureError(f"a bounded polyhedron in 3-D needs k ≥ 4 facets; got k={k}")
    _check_count(k, f"a spread of {k}")
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    r = np.sqrt(1.0 - z * z)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.column_stack((r * np.cos(phi), r * np.sin(phi), z))


def facets_for(dimension: int, facets) -> np.ndarray:
    """Returns the facet matrix (k, dimension) described by ``facets``.

    ``facets`` is an int n (the n-gon, for a 2-D bound), a pair (n, m) (the paper's sphere, for a
    3-D bound) or an explicit array of facet normals whose rows are normalised here.
    """
    if isinstance(facets, np.ndarray) or (
        isinstance(facets, (list, tuple)) and facets and isinstance(facets[0], (list, tuple))
    ):
        F = np.asarray(facets, dtype=float)
        if F.ndim != 2 or F.shape[1] != dimension:
            raise FixtureError(f"explicit facets must have shape (k, {dimension}); got {F.shape}")
        _check_count(len(F), "the explicit facet list")
        lengths = np.linalg.norm(F, axis=1)
        if np.any(lengths < 1e-12) or not np.all(np.isfinite(F)):
            raise FixtureError("explicit facet normals must be finite and non-zero")
        F = F / lengths[:, None]
        if not is_bounded(F):
            raise FixtureError(f"the {len(F)} explicit facets do not bound a polyhedron")
        return F
    if dimension == 2:
        if not isinstance(facets, (int, np.integer)):
            raise FixtureError(f"a 2-D (circle) bound takes facets = n, an int; got {facets!r}")
        return circle_facets(int(facets))
    if dimension == 3:
        if isinstance(facets, (int, np.integer)):
            raise FixtureError(
                f"a 3-D (sphere) bound takes facets = (n, m), the paper's n×m; got {facets!r}"
            )
        pair = tuple(facets) if isinstance(facets, (list, tuple)) else ()
        if len(pair) != 2 or not all(isinstance(v, (int, np.integer)) for v in pair):
            raise FixtureError(
                f"a 3-D (sphere) bound takes facets = (n, m), two ints, the paper's n×m; "
                f"got {facets!r}"
            )
        return sphere_facets(int(pair[0]), int(pair[1]))
    raise FixtureError(f"polyhedral bounds exist for 2-D and 3-D errors, not {dimension}-D")


def is_bounded(F: np.ndarray) -> bool:
    """Returns True if ``{e : F e ≤ 1}`` is bounded, i.e. the origin is inside conv(rows of F)."""
    dimension = F.shape[1]
    if len(F) <= dimension:
        return False
    try:
        hull = ConvexHull(F)
    except QhullError:
        return False
    # Qhull's facets satisfy normal·x + offset ≤ 0 inside; the origin is strictly inside iff
    # every offset is negative.
    return bool(np.all(hull.equations[:, -1] < -1e-9))


def circumradius(F: np.ndarray) -> float:
    """Returns max |e| over the polyhedron ``{e : F e ≤ 1}``: how far it reaches past the ball.

    1.0 means the polyhedron is the unit ball; the paper's approximation approaches 1 from above
    as the number of facets grows. Computed from the vertices (dual hull of the facet normals).
    """
    hull = ConvexHull(F)
    # Each facet of conv(F) is a vertex v of the polyhedron, with normal·v = 1: v = normal/-offset.
    vertices = hull.equations[:, :-1] / -hull.equations[:, -1:]
    return float(np.max(np.linalg.norm(vertices, axis=1)))


def _unique_rows(F: np.ndarray) -> np.ndarray:
    rounded = np.round(F, 12) + 0.0  # "+ 0.0" turns -0.0 into 0.0 so equal rows compare equal
    _, index = np.unique(rounded, axis=0, return_index=True)
    return F[np.sort(index)]
