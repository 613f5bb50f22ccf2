"""Small 3-D vector helpers used on the control tick.

They exist because the tick is budgeted in microseconds: ``numpy.cross`` costs about 16 µs on a
3-vector here, the explicit formula below in Python floats about 0.7 µs. Everything else
(rotations, transforms, splines) comes from Drake.
"""

import math

import numpy as np

from vf_drake.errors import FixtureError


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Returns a × b for two 3-vectors (arrays or sequences)."""
    # Python floats: arithmetic on numpy scalars costs three times as much.
    a0, a1, a2 = a.tolist() if isinstance(a, np.ndarray) else a
    b0, b1, b2 = b.tolist() if isinstance(b, np.ndarray) else b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def norm3(a: np.ndarray) -> float:
    """Returns the Euclidean norm of a short vector, as a Python float."""
    return math.sqrt(float(a @ a))


def unit(a, *, name: str = "vector") -> np.ndarray:
    """Returns ``a / |a|`` as a float array; raises ``FixtureError`` naming ``name`` if |a| ≈ 0."""
    a = np.asarray(a, dtype=float)
    length = math.sqrt(float(a @ a))
    if not math.isfinite(length) or length < 1e-12:
        raise FixtureError(f"{name} must be a finite, non-zero vector; got {a.tolist()}")
    return a / length


def perpendicular_basis(d: np.ndarray) -> np.ndarray:
    """Returns a 3×2 matrix whose columns are an orthonormal basis of the plane ⊥ unit vector d.

    The basis is a deterministic function of d (it starts from the world axis least aligned with
    d), so a polyhedral approximation built on it does not spin from tick to tick: the paper's
    rotation R₃ of eq. 22.13, which "is not unique".
    """
    # In Python floats: on a 3-vector, numpy's per-call overhead costs more than the arithmetic.
    x, y, z = d.tolist()
    ax, ay, az = abs(x), abs(y), abs(z)
    k = 0 if ax <= ay and ax <= az else (1 if ay <= az else 2)
    dk = (x, y, z)[k]
    b = [-x * dk, -y * dk, -z * dk]  # e_k − d d_k
    b[k] += 1.0
    scale = 1.0 / math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    p, q, r = b[0] * scale, b[1] * scale, b[2] * scale
    return np.array([[p, y * r - z * q], [q, z * p - x * r], [r, x * q - y * p]])


def clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    """Returns v scaled down, if needed, so that |v| ≤ limit (limit ≥ 0)."""
    length = math.sqrt(float(v @ v))
    if length <= limit:
        return v
    return v * (limit / length)


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Returns the angle in [0, π] between two unit 3-vectors, accurate near 0 and π (rad)."""
    return math.atan2(norm3(cross3(a, b)), float(a @ b))


def twist(omega, v) -> np.ndarray:
    """The spatial velocity [ω; v] as one 6-vector (``np.r_`` costs ~5 µs a call; this ~1 µs)."""
    out = np.empty(6)
    out[:3] = omega
    out[3:] = v
    return out
