"""The geometry of a circular-needle bite (§22.4.3), free of any robot.

Given the entry point a, the exit point b on the tissue surface (unit normal n̂, pointing out of
the tissue) and the needle radius r, the path of least tissue damage is the circle of radius r
through a and b in the plane that holds the chord a→b and n̂ (the paper's "ideal path" i of
Fig. 22.9). Its centre o lies h = √(r² − (c/2)²) above the chord's midpoint (c = |b − a|), so
the arc under the surface is the minor one, of angle 2·asin(c / 2r), reaching r − h deep.

The needle turns about the normal of its plane m̂ = û × n̂ (û = (b − a)/c): a positive rotation
about m̂ carries the tip from a down through the tissue to b. The tip's tangent at a, ê = m̂ ×
(a − o)/r, is the paper's entry direction e.

All values are SI (m, rad) and in world unless a name says otherwise.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix

from vf_drake.checks import finite_positive
from vf_drake.errors import FixtureError
from vf_drake.geometry import unit


@dataclass(frozen=True)
class BiteGeometry:
    """The ideal bite through two surface points.

    Attributes:
        entry_W: a, the entry point (m), shape (3,).
        exit_W: b, the exit point (m), shape (3,).
        normal_W: n̂, the surface normal out of the tissue, made ⊥ to the chord (unit), (3,).
        radius: r, the needle radius (m).
        chord_W: û, the unit direction from a to b, shape (3,).
        plane_normal_W: m̂ = û × n̂, the normal of the needle plane during the bite (unit), (3,).
        center_W: o, the centre of the ideal circle (m), shape (3,).
        entry_direction_W: ê, the tip's tangent at a, into the tissue (unit), shape (3,).
        exit_direction_W: The tip's tangent at b, out of the tissue (unit), shape (3,).
        arc_angle: The angle of the arc under the surface (rad).
        depth: The arc's greatest depth under the surface, r − h (m).
    """

    entry_W: np.ndarray
    exit_W: np.ndarray
    normal_W: np.ndarray
    radius: float
    chord_W: np.ndarray
    plane_normal_W: np.ndarray
    center_W: np.ndarray
    entry_direction_W: np.ndarray
    exit_direction_W: np.ndarray
    arc_angle: float
    depth: float

    @classmethod
    def Make(cls, entry_W, exit_W, normal_W, radius: float) -> "BiteGeometry":
        """Computes the ideal bite from a, b, n̂ (any length) and r.

        Raises:
            FixtureError: r is not > 0, the points coincide, the chord is longer than 2r (no
                circle of radius r passes through both), or n̂ is parallel to the chord.
        """
        a = np.asarray(entry_W, dtype=float).reshape(3)
        b = np.asarray(exit_W, dtype=float).reshape(3)
        radius = finite_positive(radius, "the needle radius", "m")
        chord = float(np.linalg.norm(b - a))
        if chord < 1e-9:
            raise FixtureError("the entry and exit points coincide")
        if chord >= 2.0 * radius:
            raise FixtureError(
                f"the entry and exit points are {chord * 1e3:.2f} mm apart; a needle of radius "
                f"{radius * 1e3:.2f} mm reaches at most {2e3 * radius:.2f} mm"
            )
        u = (b - a) / chord
        n = unit(normal_W, name="the surface normal")
        n = n - u * float(u @ n)  # the surface holds the chord
        if np.linalg.norm(n) < 1e-6:
            raise FixtureError("the surface normal is parallel to the entry–exit line")
        n = unit(n)
        m = np.cross(u, n)
        h = math.sqrt(radius * radius - 0.25 * chord * chord)
        o = 0.5 * (a + b) + h * n
        return cls(
            entry_W=a,
            exit_W=b,
            normal_W=n,
            radius=radius,
            chord_W=u,
            plane_normal_W=m,
            center_W=o,
            entry_direction_W=np.cross(m, a - o) / radius,
            exit_direction_W=np.cross(m, b - o) / radius,
            arc_angle=2.0 * math.asin(0.5 * chord / radius),
            depth=radius - h,
        )

    def point_at(self, angle) -> np.ndarray:
        """Points of the ideal circle ``angle`` (rad) past a in the direction of the bite (m).

        Args:
            angle: A scalar or an array of shape (k,).

        Returns:
            Shape (3,) for a scalar angle, (k, 3) for an array.
        """
        angle = np.asarray(angle, dtype=float)
        w = self.entry_W - self.center_W
        m = self.plane_normal_W
        c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
        return self.center_W + c * w + s * np.cross(m, w)

    def angle_of(self, p_W) -> np.ndarray:
        """The angle (rad) past a of the points' projections on the needle plane, (k,) or ()."""
        p = np.asarray(p_W, dtype=float)
        w0 = self.entry_W - self.center_W
        w = p - self.center_W
        m = self.plane_normal_W
        return np.arctan2(np.cross(w0, w) @ m, w @ w0)

    def distance_to_circle(self, p_W) -> np.ndarray:
        """The distance (m) of each point from the ideal circle, shape (k,) or () for one point."""
        w = np.asarray(p_W, dtype=float) - self.center_W
        out_of_plane = w @ self.plane_normal_W
        in_plane = w - out_of_plane[..., None] * self.plane_normal_W
        radial = np.linalg.norm(in_plane, axis=-1) - self.radius
        return np.hypot(out_of_plane, radial)

    def height(self, p_W) -> np.ndarray:
        """Signed height (m) of each point above the surface plane; negative in the tissue."""
        return (np.asarray(p_W, dtype=float) - self.entry_W) @ self.normal_W


def rotation_about(axis_W, angle: float) -> np.ndarray:
    """The rotation matrix of ``angle`` (rad) about the unit ``axis_W``, shape (3, 3)."""
    return RotationMatrix(AngleAxis(float(angle), unit(axis_W))).matrix()


def rotation_taking(from_W, to_W, *, about=None) -> np.ndarray:
    """The rotation (3, 3) turning the unit vector ``from_W`` onto ``to_W``.

    Without ``about`` it is the smallest such rotation (about from × to). With ``about`` it
    turns about that axis, by the angle between the two vectors seen along it (so possibly the
    long way round); it reaches ``to_W`` exactly when both vectors are ⊥ ``about``.
    """
    f = unit(from_W)
    t = unit(to_W)
    if about is None:
        axis = np.cross(f, t)
        s = float(np.linalg.norm(axis))
        if s < 1e-12:
            if float(f @ t) > 0:
                return np.eye(3)
            k = int(np.argmin(np.abs(f)))
            axis = np.cross(f, np.eye(3)[k])
        return rotation_about(axis, math.atan2(s, float(f @ t)))
    k = unit(about)
    angle = math.atan2(float(np.cross(f, t) @ k), float(f @ t))
    return rotation_about(k, angle)


@dataclass
class Crossings:
    """Where a path enters and leaves the tissue.

    The stitch follows the needle's last track: the entry is the last downward crossing of the
    surface before the path's deepest point, the exit the first upward crossing after it. A
    crossing point is interpolated linearly between the two samples on either side.

    Attributes:
        entry_W: Entry crossing point (m), shape (3,), or None if the path never went in.
        exit_W: Exit crossing point (m), shape (3,), or None if it never came out.
        entry_index: Sample index just after the entry crossing, or None.
        exit_index: Sample index just after the exit crossing, or None.
        entry_time, exit_time: The interpolated crossing times (s), or None.
    """

    entry_W: np.ndarray | None
    exit_W: np.ndarray | None
    entry_index: int | None = None
    exit_index: int | None = None
    entry_time: float | None = None
    exit_time: float | None = None


def surface_crossings(p_W: np.ndarray, height: np.ndarray, t: np.ndarray | None = None):
    """Finds where a sampled path enters and leaves the tissue (see :class:`Crossings`).

    Args:
        p_W: The path's points (m), shape (k, 3).
        height: Their signed heights above the surface (m), shape (k,); < 0 is in the tissue.
        t: Their times (s), shape (k,), or None.
    """
    p_W = np.asarray(p_W, dtype=float)
    height = np.asarray(height, dtype=float)
    if height.size == 0 or np.min(height) >= 0.0:
        return Crossings(None, None)
    deepest = int(np.argmin(height))
    above = height > 0.0
    # Indices k with sample k-1 above and sample k at or below the surface.
    down = np.flatnonzero(above[:-1] & ~above[1:]) + 1
    up = np.flatnonzero(~above[:-1] & above[1:]) + 1
    down = down[down <= deepest]
    up = up[up > deepest]
    result = Crossings(None, None)
    if down.size:
        k = int(down[-1])
        result.entry_W, result.entry_time = _interpolate(p_W, height, t, k)
        result.entry_index = k
    if up.size:
        k = int(up[0])
        result.exit_W, result.exit_time = _interpolate(p_W, height, t, k)
        result.exit_index = k
    return result


def _interpolate(p_W, height, t, k):
    """The zero crossing of ``height`` between samples k-1 and k: (point, time or None)."""
    h0, h1 = height[k - 1], height[k]
    s = h0 / (h0 - h1) if h0 != h1 else 0.0
    point = p_W[k - 1] + s * (p_W[k] - p_W[k - 1])
    time = None if t is None else float(t[k - 1] + s * (t[k] - t[k - 1]))
    return point, time
