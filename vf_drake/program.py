"""FixtureProgram: the per-tick problem of §22.2 in Drake's MathematicalProgram, built once.

Over the joint step Δq (n joints) it solves

    min  Σ_i w_i ‖M_i Δq − t_i‖² + ‖W_q Δq‖²
    s.t. ‖C_i Δq + d_i‖ ≤ ε_i   (Lorentz cone, or the paper's facets F_i (C_i Δq + d_i) ≤ ε_i)
         lo_i ≤ C_i Δq + d_i ≤ hi_i   (interval bounds)
         max(q_min − q, −q̇_max h) ≤ Δq ≤ min(q_max − q, q̇_max h)

The program is built once for a set of fixtures; each tick only changes coefficients
(``UpdateCoefficients``, ``set_bounds``), never the structure — rebuilding from symbolic
expressions costs milliseconds. Every binding's description names its fixture. After the solve
the step is checked against every bound and the objective before it is allowed to move the
robot (:mod:`vf_drake.safety`).
"""

import math
import time
from collections.abc import Sequence

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    GurobiSolver,
    MathematicalProgram,
    MathematicalProgramResult,
    MosekSolver,
    OsqpSolver,
    ScsSolver,
    SolutionResult,
    SolverOptions,
)

from vf_drake.errors import SolverError, format_choices
from vf_drake.fixtures.base import Fixture, FixtureRows
from vf_drake.fixtures.joint_limits import JointLimits
from vf_drake.polyhedra import facets_for
from vf_drake.safety import SafetyLimits, Status, TickReport

#: Solvers by the name a scenario or caller uses; ``cones`` says if it takes Lorentz cones.
SOLVERS = {
    "clarabel": (ClarabelSolver, True),
    "osqp": (OsqpSolver, False),
    "scs": (ScsSolver, True),
    "gurobi": (GurobiSolver, True),
    "mosek": (MosekSolver, True),
}

#: Options under which each solver holds hard bounds to 1e-6 (checked after every solve anyway).
#: OSQP at Drake's defaults violates bounds by up to 1e-3, so it is tightened and polished.
DEFAULT_SOLVER_OPTIONS = {
    "osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": 1, "max_iter": 20000},
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100000},
}

#: Fraction of ``bound_tolerance`` accepted while an approach bound equals the current error.
RATCHET_FRACTION = 0.01

#: Reference speed (m/s) that sets the program's internal unit of motion, s = speed · h: the step
#: is solved for Δq/s, so that costs and bounds are O(1) for the solver. Unscaled, a tick's
#: costs are ~1e-11 — below Clarabel's absolute gap tolerance, which then stops early.
SPEED_SCALE = 0.01

_INFEASIBLE = {
    SolutionResult.kInfeasibleConstraints,
    SolutionResult.kInfeasibleOrUnbounded,
    SolutionResult.kDualInfeasible,
}


class _Slot:
    """One fixture's bindings in the program and the buffers its coefficients go through."""

    def __init__(self, fixture: Fixture, prog, dq, n: int):
        self.fixture = fixture
        self.weight = fixture.weight
        self.cost = prog.AddQuadraticCost(np.eye(n), np.zeros(n), dq, is_convex=True)
        self.cost.evaluator().set_description(f"{fixture.name}: objective")
        dim = fixture.bound_dimension
        self.facets = None
        if dim == 0:
            self.kind = "none"
            self.bound = None
            return
        if fixture.bound_kind == "interval" or dim == 1:
            self.kind = "interval"
            self.bound = prog.AddLinearConstraint(
                np.ones((dim, n)), -np.ones(dim), np.ones(dim), dq
            )
        elif fixture.representation == "exact":
            self.kind = "cone"
            self.A = np.zeros((dim + 1, n))
            self.b = np.zeros(dim + 1)
            seed = np.vstack((np.zeros(n), np.ones((dim, n))))
            self.bound = prog.AddLorentzConeConstraint(seed, np.r_[1.0, np.zeros(dim)], dq)
        else:
            self.kind = "facets"
            self.facets = facets_for(dim, fixture.facets)
            k = len(self.facets)
            self.neg_inf = np.full(k, -np.inf)
            self.bound = prog.AddLinearConstraint(np.ones((k, n)), self.neg_inf, np.ones(k), dq)
        self.bound.evaluator().set_description(f"{fixture.name}: {self.kind} bound")

    @property
    def num_rows(self) -> int:
        """Constraint rows this slot adds (a cone of dimension k counts as k + 1)."""
        if self.kind == "none":
            return 0
        if self.kind == "facets":
            return len(self.facets)
        if self.kind == "cone":
            return self.A.shape[0]
        return self.fixture.bound_dimension


class FixtureProgram:
    """The per-tick fixture problem, built once for a fixed set of fixtures.

    Args:
        fixtures: The fixtures, in the order their rows will be passed to :meth:`Solve`. Names
            must be unique.
        joint_limits: Position and rate limits and W_q; its ``num_joints`` is n.
        solver: ``"clarabel"`` (default), ``"osqp"`` (polyhedral fixtures only), ``"scs"``,
            ``"gurobi"`` or ``"mosek"`` (if licensed).
        solver_options: Extra options for the solver, merged over
            :data:`DEFAULT_SOLVER_OPTIONS`.
        safety: Thresholds of the checks made after the solve.
    """

    def __init__(
        self,
        fixtures: Sequence[Fixture],
        joint_limits: JointLimits,
        *,
        solver: str = "clarabel",
        solver_options: dict | None = None,
        safety: SafetyLimits | None = None,
    ):
        names = [f.name for f in fixtures]
        duplicates = sorted({x for x in names if names.count(x) > 1})
        if duplicates:
            raise SolverError(f"fixture names must be unique; repeated: {duplicates}")
        self.fixtures = list(fixtures)
        self.joint_limits = joint_limits
        self.safety = safety or SafetyLimits()
        n = joint_limits.num_joints
        self.num_joints = n
        self.prog = MathematicalProgram()
        self.dq = self.prog.NewContinuousVariables(n, "dq")
        self._slots = [_Slot(f, self.prog, self.dq, n) for f in self.fixtures]
        self._box = self.prog.AddBoundingBoxConstraint(-np.ones(n), np.ones(n), self.dq)
        self._box.evaluator().set_description("joint_limits: position and rate bounds")
        W2 = joint_limits.regularization**2
        reg = self.prog.AddQuadraticCost(2.0 * np.diag(W2), np.zeros(n), self.dq, is_convex=True)
        reg.evaluator().set_description("joint_regularization: ‖W_q Δq‖²")
        self.solver_name = solver
        self._solver, self._options = _make_solver(solver, solver_options, self._slots)
        self._result = MathematicalProgramResult()
        self._lo = np.zeros(n)
        self._hi = np.zeros(n)

    @property
    def num_constraint_rows(self) -> int:
        """Rows of all fixture bounds (a Lorentz cone of dimension k counts k + 1)."""
        return sum(slot.num_rows for slot in self._slots)

    def Solve(
        self,
        rows: Sequence[FixtureRows],
        q: np.ndarray,
        period: float,
        *,
        tolerance_scale: float = 1.0,
    ) -> TickReport:
        """Updates the program with this tick's rows, solves, and checks the step.

        Args:
            rows: One :class:`FixtureRows` per fixture, in the constructor's order.
            q: The measured joint positions (rad or m), shape (n,).
            period: The control period h (s).
            tolerance_scale: Factor on every fixture tolerance (> 1 only while the user
                relaxes the constraints).

        Returns:
            A :class:`TickReport`; its ``dq`` is zero unless its status moves the robot.
        """
        n = self.num_joints
        zero = np.zeros(n)
        if not _all_finite(rows, q):
            bad = tuple(s.fixture.name for s, r in zip(self._slots, rows) if not _finite_rows(r))
            what = f"fixtures {list(bad)}" if bad else "the robot state"
            return TickReport(Status.NON_FINITE, bad, f"non-finite values from {what}", zero)

        singular = self._near_singular(rows)
        if singular:
            return TickReport(
                Status.NEAR_SINGULAR,
                singular,
                f"bounded directions of {list(singular)} have lost rank "
                f"(σ_min < {self.safety.min_singular_value:g})",
                zero,
            )

        unit = SPEED_SCALE * period
        radii = self._update(rows, q, period, tolerance_scale, 1.0 / unit)
        start = time.perf_counter()
        try:
            self._solver.Solve(self.prog, None, self._options, self._result)
        except RuntimeError as e:  # a solver that throws must not take the robot with it
            return TickReport(Status.SOLVER_FAILED, (), f"solver error: {e}", zero)
        solve_us = (time.perf_counter() - start) * 1e6
        outcome = self._result.get_solution_result()
        if outcome != SolutionResult.kSolutionFound:
            if outcome in _INFEASIBLE:
                culprits = self._violated_at_zero(rows, radii)
                return TickReport(
                    Status.INFEASIBLE,
                    culprits,
                    f"no step satisfies every bound; {list(culprits)} cannot be met from here",
                    zero,
                    solve_time_us=solve_us,
                )
            return TickReport(
                Status.SOLVER_FAILED,
                (),
                f"{self.solver_name} returned {outcome.name}",
                zero,
                solve_time_us=solve_us,
            )
        dq = self._result.get_x_val() * unit
        return self._check(rows, dq, radii, solve_us, tolerance_scale, unit)

    def _update(self, rows, q, period, scale, inv_unit) -> list:
        """Writes this tick's coefficients, in units of Δq/s, into the bindings.

        Returns each slot's bound in SI units, for the checks after the solve.
        """
        radii = []
        for slot, r in zip(self._slots, rows):
            M = r.objective_matrix
            t = r.objective_target * inv_unit
            w2 = 2.0 * slot.weight
            slot.cost.evaluator().UpdateCoefficients(
                w2 * (M.T @ M), -w2 * (t @ M), slot.weight * float(t @ t), True
            )
            radii.append(self._update_bound(slot, r, scale, inv_unit))
        lo, hi = self.joint_limits.step_bounds(q, period)
        self._lo, self._hi = lo, hi
        self._box.evaluator().set_bounds(lo * inv_unit, hi * inv_unit)
        return radii

    def _update_bound(self, slot, r, scale, inv_unit):
        """Writes one slot's bound; returns (bound in SI, the violation the check accepts).

        Outside its tolerance an ``"approach"`` fixture's bound is its current error; there the
        check accepts only 1 % of ``bound_tolerance``, so solver slack cannot ratchet the error
        up tick after tick.
        """
        fixture = slot.fixture
        C, d = r.bound_matrix, r.bound_offset
        approach = fixture.recovery == "approach"
        tol = self.safety.bound_tolerance
        if slot.kind == "none":
            return None, tol
        if slot.kind == "interval":
            if fixture.bound_kind == "interval":
                lo, hi = fixture.interval()
                # Relaxing widens the on-plane band (hi) but never lets the plane be crossed.
                lo = np.full_like(d, lo)
                hi = np.full_like(d, hi * scale)
            else:
                radius = fixture.tolerance * scale
                lo = np.full_like(d, -radius)
                hi = np.full_like(d, radius)
            if approach and (np.any(d < lo) or np.any(d > hi)):
                lo = np.minimum(lo, d)
                hi = np.maximum(hi, d)
                tol = RATCHET_FRACTION * tol
            slot.bound.evaluator().UpdateCoefficients(C, (lo - d) * inv_unit, (hi - d) * inv_unit)
            return (lo, hi), tol
        radius = fixture.tolerance * scale
        if slot.kind == "cone":
            current = math.sqrt(float(d @ d))
            slot.A[1:] = C
            slot.b[1:] = d * inv_unit
        else:
            Fd = slot.facets @ d
            current = float(np.max(Fd))
        if approach and current > radius:
            radius = current
            tol = RATCHET_FRACTION * tol
        if slot.kind == "cone":
            slot.b[0] = radius * inv_unit
            slot.bound.evaluator().UpdateCoefficients(slot.A, slot.b)
        else:
            slot.bound.evaluator().UpdateCoefficients(
                slot.facets @ C, slot.neg_inf, (radius - Fd) * inv_unit
            )
        return radius, tol

    def _near_singular(self, rows) -> tuple:
        limit = self.safety.min_singular_value
        if limit <= 0:
            return ()
        limit2 = limit * limit
        bad = []
        for slot, r in zip(self._slots, rows):
            C = r.bound_matrix
            k = C.shape[0]
            if k == 0:
                continue
            if k == 1:
                if float(C[0] @ C[0]) < limit2:
                    bad.append(slot.fixture.name)
                continue
            G = C @ C.T
            trace = float(np.trace(G))
            # σ_min² ≥ det(G)/trace(G)^(k−1): a cheap sufficient test before the exact one.
            if trace > 0 and np.linalg.det(G) / trace ** (k - 1) >= limit2:
                continue
            if np.linalg.eigvalsh(G)[0] < limit2:
                bad.append(slot.fixture.name)
        return tuple(bad)

    def _violated_at_zero(self, rows, radii) -> tuple:
        """Fixtures whose bound already excludes Δq = 0: the ones a hold is blamed on."""
        culprits = []
        for slot, r, (bound, tol) in zip(self._slots, rows, radii):
            if slot.kind != "none" and _bound_violation(slot, r.bound_offset, bound) > tol:
                culprits.append(slot.fixture.name)
        if not culprits:
            culprits = [s.fixture.name for s in self._slots if s.kind != "none"]
        return tuple(culprits)

    def _check(self, rows, dq, radii, solve_us, scale, unit) -> TickReport:
        n = self.num_joints
        zero = np.zeros(n)
        tol = self.safety.bound_tolerance
        if (
            not np.all(np.isfinite(dq))
            or np.any(dq < self._lo - tol)
            or np.any(dq > self._hi + tol)
        ):
            return TickReport(
                Status.SOLUTION_TOO_LARGE,
                ("joint_limits",),
                "the solver's step is not finite or leaves the joint position/rate box",
                zero,
                solve_time_us=solve_us,
            )
        violated = []
        residual2 = 0.0
        still2 = 0.0
        for slot, r, (bound, slot_tol) in zip(self._slots, rows, radii):
            if slot.kind != "none":
                e = r.bound_matrix @ dq + r.bound_offset
                if _bound_violation(slot, e, bound) > slot_tol:
                    violated.append(slot.fixture.name)
            res = r.objective_matrix @ dq - r.objective_target
            residual2 += slot.weight * float(res @ res)
            still2 += slot.weight * float(r.objective_target @ r.objective_target)
        residual = math.sqrt(residual2)
        if violated:
            return TickReport(
                Status.BOUND_VIOLATED,
                tuple(violated),
                f"the solver's step violates the bounds of {violated} by more than {tol:g}",
                zero,
                residual,
                solve_us,
            )
        # The slack (1e-3 of the unit of motion) absorbs the solver's optimality gap.
        if residual > self.safety.max_residual_ratio * math.sqrt(still2) + 1e-3 * unit:
            worst = max(
                zip(self._slots, rows),
                key=lambda sr: float(
                    np.linalg.norm(sr[1].objective_matrix @ dq - sr[1].objective_target)
                ),
            )[0]
            return TickReport(
                Status.RESIDUAL_TOO_LARGE,
                (worst.fixture.name,),
                f"objective residual {residual:.3g} exceeds what standing still gives",
                zero,
                residual,
                solve_us,
            )
        status = Status.RELAXED if scale > 1.0 else Status.OK
        return TickReport(status, (), "", dq.copy(), residual, solve_us)


def _bound_violation(slot: _Slot, e: np.ndarray, bound) -> float:
    """How far the bounded error e lies outside its bound (≥ 0)."""
    if slot.kind == "interval":
        lo, hi = bound
        return float(max(np.max(lo - e), np.max(e - hi), 0.0))
    if slot.kind == "cone":
        return max(0.0, math.sqrt(float(e @ e)) - bound)
    return max(0.0, float(np.max(slot.facets @ e)) - bound)


def _row_sum(r: FixtureRows) -> float:
    return float(
        r.objective_matrix.sum()
        + r.objective_target.sum()
        + r.bound_matrix.sum()
        + r.bound_offset.sum()
    )


def _finite_rows(r: FixtureRows) -> bool:
    return math.isfinite(_row_sum(r))


def _all_finite(rows, q) -> bool:
    # One sum over everything: NaN and ±inf (and overflow of absurd values) all show up.
    return math.isfinite(float(q.sum()) + sum(_row_sum(r) for r in rows))


def _make_solver(name: str, options: dict | None, slots):
    if name not in SOLVERS:
        raise SolverError(f"unknown solver '{name}'; valid choices: {format_choices(SOLVERS)}")
    cls, takes_cones = SOLVERS[name]
    solver = cls()
    if not (solver.available() and solver.enabled()):
        raise SolverError(
            f"solver '{name}' is not available in this Drake build or not licensed; use 'clarabel'"
        )
    cones = [s.fixture.name for s in slots if s.kind == "cone"]
    if cones and not takes_cones:
        raise SolverError(
            f"solver '{name}' cannot hold the exact (second-order cone) bounds of {cones}; "
            "give those fixtures representation='polyhedral' or use solver 'clarabel'"
        )
    merged = dict(DEFAULT_SOLVER_OPTIONS.get(name, {}))
    merged.update(options or {})
    solver_options = SolverOptions()
    for key, value in merged.items():
        solver_options.SetOption(solver.solver_id(), key, value)
    return solver, solver_options
