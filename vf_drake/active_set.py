"""Steps for a guessed set of active bounds: the program's optimum without calling the solver.

The program (:mod:`vf_drake.program`) minimises ½xᵀQx − mᵀx (x = Δq in the program's units,
Q symmetric positive definite) under its bounds. Its first try is the objective's own
minimiser x₀ = Q⁻¹m. When x₀ leaves some bounds, those are the natural guess of the bounds
active at the optimum, and two kinds of guess have an exact answer from Q's Cholesky factor:

* **linear rows** (interval bounds, facets, the joint box) held at equality, ``A x = g``:
  x = x₀ + Q⁻¹Aᵀν with (A Q⁻¹ Aᵀ) ν = g − A x₀ — one triangular solve per row and a k×k
  system (:func:`EqualityStep`);
* **one norm bound** held on its sphere, ``‖C x + d‖ = ρ``: stationarity gives
  (Q + μCᵀC) x = m − μCᵀd, so y = C x + d = (I + μS)⁻¹ y₀ with S = C Q⁻¹ Cᵀ (k×k, k ≤ 3).
  In S's eigenbasis ‖y(μ)‖ is a scalar function that decreases in μ; its root ‖y‖ = ρ is
  found by a safeguarded Newton iteration in Python floats (:func:`SphereStep`).

Both return the candidate and its multipliers. The caller accepts a candidate only if the
multipliers have the sign of an active bound and every other bound and the box hold — then the
KKT conditions of the convex program hold and the candidate is its optimum; otherwise the
solver decides. Nothing here is trusted without that check.
"""

import math

import numpy as np
from scipy.linalg.lapack import dposv, dpotrs, dsyev

#: Newton iterations on the sphere's multiplier before giving up (converges in ~3–6).
MAX_NEWTON_ITERATIONS = 50

#: Relative accuracy of ‖C x + d‖ = ρ at which the iteration stops.
SPHERE_TOLERANCE = 1e-12


def EqualityStep(factor: np.ndarray, x0: np.ndarray, A: np.ndarray, g: np.ndarray):
    """min ½xᵀQx − mᵀx subject to A x = g.

    Args:
        factor: Q's upper Cholesky factor, as LAPACK's ``dposv``/``dpotrf`` return it, (n, n).
        x0: The unconstrained minimiser Q⁻¹m, shape (n,).
        A: The active rows, shape (k, n).
        g: Their values, shape (k,).

    Returns:
        ``(x, ν)``, shape (n,) and (k,), with x = x₀ + Q⁻¹Aᵀν; None when A Q⁻¹ Aᵀ is not
        positive definite (dependent rows).
    """
    K, info = dpotrs(factor, A.T)
    if info != 0:
        return None
    S = A @ K
    _, nu, info = dposv(S, g - A @ x0)
    if info != 0:
        return None
    return x0 + K @ nu, nu


def SphereStep(factor: np.ndarray, x0: np.ndarray, C: np.ndarray, d: np.ndarray, radius: float):
    """min ½xᵀQx − mᵀx subject to ‖C x + d‖ = ρ, for x₀ outside the ball (‖C x₀ + d‖ > ρ).

    Args:
        factor: Q's upper Cholesky factor, (n, n).
        x0: The unconstrained minimiser Q⁻¹m, shape (n,).
        C: The bound's rows, shape (k, n), full row rank.
        d: Its offset, shape (k,).
        radius: ρ > 0.

    Returns:
        ``(x, μ)`` with μ ≥ 0 the multiplier of ½(‖C x + d‖² − ρ²) and ‖C x + d‖ = ρ to
        :data:`SPHERE_TOLERANCE` (relative); after :data:`MAX_NEWTON_ITERATIONS` without
        converging, the last μ known to lie on the feasible side (‖C x + d‖ < ρ).
        None if S is singular, or if ρ is too small for the iteration's floats (≲ 1e-100).
    """
    K, info = dpotrs(factor, C.T)
    if info != 0 or not radius > 0:
        return None
    s, V, info = dsyev(C @ K)  # LAPACK's symmetric eigensolver: ~4× cheaper than eigh here
    if info != 0:
        return None
    z = (V.T @ (C @ x0 + d)).tolist()
    s = s.tolist()
    if not s[0] > 0:
        return None
    squares = [zi * zi for zi in z]
    norm0 = math.sqrt(sum(squares))
    if not norm0 > radius:
        return None
    # ‖y(μ)‖ ≤ ‖y₀‖ / (1 + μ s_min): this μ is on the feasible side.
    feasible, infeasible = (norm0 / radius - 1.0) / s[0], 0.0
    mu = 0.0
    target = 1.0 / radius
    for _ in range(MAX_NEWTON_ITERATIONS):
        # ψ(μ) = 1/‖y(μ)‖ − 1/ρ rises through 0; ψ' from ‖y‖² = Σ z²/(1 + μs)².
        norm2 = 0.0
        slope = 0.0
        for zz, si in zip(squares, s):
            f = 1.0 / (1.0 + mu * si)
            f2 = zz * f * f
            norm2 += f2
            slope += f2 * si * f
        norm = math.sqrt(norm2)
        if abs(norm - radius) <= SPHERE_TOLERANCE * radius:
            break
        cube = norm2 * norm
        if not cube > 0.0:  # ‖y‖³ underflows: a ball of radius ≲ 1e-100 m; the solver decides
            return None
        if norm > radius:
            infeasible = mu
        else:
            feasible = mu
        psi = 1.0 / norm - target
        dpsi = slope / cube  # d(1/‖y‖)/dμ = (Σ z² s/(1+μs)³) / ‖y‖³
        step = mu - psi / dpsi if dpsi > 0 else -1.0
        # Newton inside the bracket; otherwise bisect it.
        mu = step if infeasible < step < feasible else 0.5 * (infeasible + feasible)
    else:
        mu = feasible
    y = V @ np.array([zi / (1.0 + mu * si) for zi, si in zip(z, s)])
    return x0 - K @ (mu * y), mu
