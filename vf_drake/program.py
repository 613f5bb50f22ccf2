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

Each tick first tries the minimiser of the objective alone, Δq* = −Q⁻¹b (one Cholesky solve,
LAPACK's ``dposv``): when Δq* satisfies every bound and the joint box strictly, it is the
optimum of the whole program (the KKT conditions hold with zero multipliers), and the solver is
not called — the first step of an active-set method. The fixtures' nominal motion drives their
errors back to zero, so in normal operation no bound is active and this is the common tick.
When a bound binds (the surgeon pushes against a fixture, a target jumps), the bounds Δq*
leaves are guessed active (:mod:`vf_drake.active_set`): linear rows held at equality, or one
norm bound held on its sphere; when the multipliers have the right sign and every bound and
the box hold, that step is the optimum (KKT) and the solver is still not called. Otherwise the
solver decides, and the try is skipped for 1, 2, 4, … up to
:data:`MAX_UNCONSTRAINED_BACKOFF` ticks after each such miss, so a run of ticks the guess cannot
answer does not pay for it each time.
"""

import math
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import NamedTuple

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
from scipy.linalg.lapack import dposv

from vf_drake.active_set import EqualityStep, SphereStep
from vf_drake.errors import FixtureError, SolverError, format_choices
from vf_drake.fixtures.base import Fixture, FixtureRows, damped_limits, kept_gap
from vf_drake.fixtures.joint_limits import JointLimits
from vf_drake.geometry import norm3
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
#: Clarabel works in the program's scaled units (a bound of 0.1 mm is ~10 there), where 1e-6
#: is ample; without refinement, equilibration and presolve it takes 5 iterations, not 8
#: (50 µs instead of 72 µs on the virtual RCM), with the same step to 1e-12 m.
DEFAULT_SOLVER_OPTIONS = {
    "clarabel": {
        "tol_gap_abs": 1e-6,
        "tol_gap_rel": 1e-6,
        "tol_feas": 1e-6,
        "tol_ktratio": 1e-5,
        "iterative_refinement_enable": False,
        "equilibrate_enable": False,
        "presolve_enable": False,
    },
    "osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": 1, "max_iter": 20000},
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100000},
}

#: The unconstrained step is tried only when the regularisation keeps Q's condition number
#: below ~1/this (min eigenvalue bound over the largest diagonal entry); below it LAPACK's step
#: could be wrong along the fixtures' null space, and the solver decides.
MIN_CONDITIONING = 1e-12

#: The most ticks the unconstrained try is skipped after it missed (see the module docstring).
MAX_UNCONSTRAINED_BACKOFF = 16

#: The most ticks the program goes without closing in (:meth:`FixtureProgram._bound_radius`)
#: after closing in left no step: a fixture blocked on its way back (a joint limit, another
#: bound) would otherwise cost a second solve every tick.
MAX_CLOSE_IN_BACKOFF = 64

#: Active-set iterations after the unconstrained try misses (rows join or leave the set).
MAX_ACTIVE_SET_ITERATIONS = 8

#: How far a step from the active-set guess may lie outside a bound or the joint box, as a
#: fraction of what the solver's step is allowed (``bound_tolerance``): rounding only.
ACTIVE_SET_SLACK = 1e-3

#: The arrays of a :class:`~vf_drake.fixtures.base.FixtureRows`, whose shapes are checked.
_ROW_FIELDS = ("objective_matrix", "objective_target", "bound_matrix", "bound_offset")

#: How far, relative to its terms |a|·|x| + |g|, a row the active-set step holds at equality
#: may miss it: rounding, not a step stopped short by an ill-conditioned Q. On the bench's
#: polyhedral ball the solver then runs on 4.6 % of ticks (3.5 % without the check, 35 % at 1e-7).
ON_BOUND_RELATIVE = 1e-5

#: Fraction of ``bound_tolerance`` accepted while an approach bound equals the current error.
RATCHET_FRACTION = 0.01

#: Reference speed (m/s) that sets the program's internal unit of motion, s = speed · h: the step
#: is solved for Δq/s, so that costs and bounds are O(1) for the solver. Unscaled, a tick's
#: costs are ~1e-11 — below Clarabel's absolute gap tolerance, which then stops early.
SPEED_SCALE = 0.01


class _TickTerms(NamedTuple):
    """One tick's program terms, as the step checks read them (SI; stacked over the fixtures).

    Attributes:
        rows: The fixtures' :class:`FixtureRows`, in the program's order.
        radii: Each slot's ``(bound, tolerance)`` (:meth:`FixtureProgram._bound_radius`).
        tolerance_scale: The factor on every tolerance (> 1 while the user relaxes; not on a
            fixture that does not relax, ``Fixture.relaxes``).
        unit: The program's unit of motion, ``SPEED_SCALE · h`` (m).
        M, t: The objective's rows (k_o, n) and target (k_o,), each scaled by √w.
        tt: t·t.
        C, d: The bounds' rows (k_b, n) and current errors (k_b,).
    """

    rows: Sequence[FixtureRows]
    radii: list
    tolerance_scale: float
    unit: float
    M: np.ndarray
    t: np.ndarray
    tt: float
    C: np.ndarray
    d: np.ndarray


_INFEASIBLE = {
    SolutionResult.kInfeasibleConstraints,
    SolutionResult.kInfeasibleOrUnbounded,
    SolutionResult.kDualInfeasible,
}


class _Slot:
    """One fixture's bound in the program and the buffers its coefficients go through."""

    def __init__(self, fixture: Fixture, prog, dq, n: int):
        self.fixture = fixture
        dim = fixture.bound_dimension
        self.dim = dim
        self.facets = None
        if dim == 0:
            self.kind = "none"
            self.bound = None
            return
        if fixture.bound_kind == "interval" or dim == 1:
            self.kind = "interval"
            self.lb = np.zeros(dim)
            self.ub = np.zeros(dim)
            # The (lo, hi) of the last tick and the rows of it (read-only), for dim > 1.
            self.interval = None
            self.bound = prog.AddLinearConstraint(
                np.ones((dim, n)), -np.ones(dim), np.ones(dim), dq
            )
        elif fixture.representation == "exact":
            self.kind = "cone"
            self.A = np.zeros((dim + 1, n))
            self.b = np.zeros(dim + 1)
            seed = np.vstack((np.zeros(n), np.ones((dim, n))))
            self.bound = prog.AddLorentzConeConstraint(seed, self.b + np.eye(dim + 1)[0], dq)
        else:
            self.kind = "facets"
            self.facets = facets_for(dim, fixture.facets)
            k = len(self.facets)
            self.neg_inf = np.full(k, -np.inf)
            self.bound = prog.AddLinearConstraint(np.ones((k, n)), self.neg_inf, np.ones(k), dq)
        self.bound.evaluator().set_description(f"{fixture.name}: {self.kind} bound")
        self.evaluator = self.bound.evaluator()

    @property
    def num_rows(self) -> int:
        """Constraint rows this slot adds (a cone of dimension k counts as k + 1)."""
        if self.kind == "none":
            return 0
        if self.kind == "facets":
            return len(self.facets)
        if self.kind == "cone":
            return self.A.shape[0]
        return self.dim


class FixtureProgram:
    """The per-tick fixture problem, built once for a fixed set of fixtures.

    The objective is one quadratic cost, Σ_i w_i ‖M_i Δq − t_i‖² + ‖W_q Δq‖², rebuilt from the
    stacked rows each tick (one binding, described with every fixture's name); each fixture's
    bound is its own binding, described with its name, so a hold can name who conflicts.

    Args:
        fixtures: The fixtures, in the order their rows will be passed to :meth:`Solve`. Names
            must be unique (else a ``FixtureError``).
        joint_limits: Position and rate limits and W_q; its ``num_joints`` is n.
        solver: ``"clarabel"`` (default), ``"osqp"`` (polyhedral fixtures only), ``"scs"``,
            ``"gurobi"`` or ``"mosek"`` (if licensed).
        solver_options: Extra options for the solver, merged over
            :data:`DEFAULT_SOLVER_OPTIONS`.
        safety: Thresholds of the checks made after the solve.
        unconstrained_first: Try the objective's own minimiser before the solver (see the
            module docstring); False calls the solver on every tick (e.g. to time it).
    """

    def __init__(
        self,
        fixtures: Sequence[Fixture],
        joint_limits: JointLimits,
        *,
        solver: str = "clarabel",
        solver_options: dict | None = None,
        safety: SafetyLimits | None = None,
        unconstrained_first: bool = True,
    ):
        names = [f.name for f in fixtures]
        duplicates = sorted({x for x in names if names.count(x) > 1})
        if duplicates:
            raise FixtureError(f"fixture names must be unique; repeated: {duplicates}")
        self.fixtures = list(fixtures)
        self.joint_limits = joint_limits
        self.safety = safety or SafetyLimits()
        n = joint_limits.num_joints
        self.num_joints = n
        self.prog = MathematicalProgram()
        self.dq = self.prog.NewContinuousVariables(n, "dq")
        self._objective = self.prog.AddQuadraticCost(np.eye(n), np.zeros(n), self.dq, True)
        self._objective.evaluator().set_description(
            "objective: " + ", ".join(names) + ", joint_regularization ‖W_q Δq‖²"
        )
        self._regularization = 2.0 * np.diag(joint_limits.regularization**2)
        self._min_regularization = 2.0 * float(np.min(joint_limits.regularization**2))
        self.unconstrained_first = bool(unconstrained_first)
        self.Reset()
        self._slots = [_Slot(f, self.prog, self.dq, n) for f in self.fixtures]
        offset = 0
        for slot in self._slots:
            slot.start, slot.stop = offset, offset + slot.dim
            offset = slot.stop
        self._bound_rows = offset
        self._C_shape, self._d_shape = (offset, n), (offset,)  # the rows' stacked shapes
        self._bounded = [s for s in self._slots if s.kind != "none"]
        self._root_weights = [float(np.sqrt(f.weight)) for f in self.fixtures]
        self._unit_weights = all(f.weight == 1.0 for f in self.fixtures)
        self._box = self.prog.AddBoundingBoxConstraint(-np.ones(n), np.ones(n), self.dq)
        self._box.evaluator().set_description("joint_limits: position and rate bounds")
        # The evaluators written every solved tick, fetched once.
        self._objective_cost = self._objective.evaluator()
        self._box_bounds = self._box.evaluator()
        self.solver_name = solver
        self._solver, self._options = _make_solver(solver, solver_options, self._slots)
        self._result = MathematicalProgramResult()
        self._lo = np.zeros(n)
        self._hi = np.zeros(n)
        self._eye = np.eye(n)  # the box's rows, for the active-set guess

    def Reset(self) -> None:
        """Forgets the backoffs, for a new run from the start: a run that ended in one would
        otherwise skip the unconstrained try, or closing in, on the next run's first ticks."""
        self._skip_unconstrained = 0  # ticks left before the next try
        self._unconstrained_backoff = 0  # the skip after the next miss
        self._skip_close_in = 0  # likewise for closing in on a tolerance
        self._close_in_backoff = 0

    def _CheckRowShapes(self, rows) -> None:
        """Raises a FixtureError naming the first fixture whose rows have the wrong shapes (a
        fixture of the user's: bound_dimension rows of n joints, a target per objective row)."""
        n = self.num_joints
        if len(rows) != len(self._slots):
            raise FixtureError(f"{len(rows)} fixtures' rows for {len(self._slots)} fixtures")
        for slot, r in zip(self._slots, rows):
            k = slot.dim
            shapes = {name: np.shape(getattr(r, name, None)) for name in _ROW_FIELDS}
            k_o = shapes["objective_matrix"][:1]
            expected = {
                "objective_matrix": k_o + (n,),
                "objective_target": k_o,
                "bound_matrix": (k, n),
                "bound_offset": (k,),
            }
            for name, shape in shapes.items():
                if shape != expected[name]:
                    raise FixtureError(
                        f"fixture '{slot.fixture.name}': compute_rows returned {name} of shape "
                        f"{shape}; expected {expected[name]} (bound_dimension {k}, {n} joints)"
                    )
        raise FixtureError("the fixtures' rows do not stack")  # only reached on a bug of ours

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
            tolerance_scale: Factor on every fixture tolerance but a speed cap's
                (``Fixture.relaxes``; > 1 only while the user
                relaxes the constraints).

        Returns:
            A :class:`TickReport`; its ``dq`` is zero unless its status moves the robot.
        """
        # The objective's rows, each scaled by √w_i, stacked.
        try:
            if self._unit_weights:
                M = np.concatenate([r.objective_matrix for r in rows])
                t = np.concatenate([r.objective_target for r in rows])
            else:
                weights = self._root_weights
                M = np.concatenate([r.objective_matrix * w for r, w in zip(rows, weights)])
                t = np.concatenate([r.objective_target * w for r, w in zip(rows, weights)])
            C = np.concatenate([r.bound_matrix for r in rows])
            d = np.concatenate([r.bound_offset for r in rows])
        except (ValueError, TypeError, AttributeError):
            self._CheckRowShapes(rows)
            raise
        if (
            C.shape != self._C_shape
            or d.shape != self._d_shape
            or M.shape != (t.shape[0], self.num_joints)
        ):
            self._CheckRowShapes(rows)
        # One sum of squares over everything: NaN, ±inf, and values so absurd (≳ 1e154) that
        # the program's products overflow (a prismatic joint read as 1e300 m) all show up.
        tt = float(t @ t)
        if not math.isfinite(_squares(M) + tt + _squares(C) + _squares(d) + _squares(q)):
            bad = tuple(s.fixture.name for s, r in zip(self._slots, rows) if not _finite_rows(r))
            what = f"fixtures {list(bad)}" if bad else "the robot state"
            return TickReport(
                Status.NON_FINITE,
                bad,
                f"non-finite or overflowing values from {what}",
                self._zero_step(),
            )

        singular = self._near_singular(rows)
        if singular:
            return TickReport(
                Status.NEAR_SINGULAR,
                singular,
                f"bounded directions of {list(singular)} have lost rank "
                f"(σ_min < {self.safety.min_singular_value:g})",
                self._zero_step(),
            )

        unit = SPEED_SCALE * period
        # The objective in the program's units: ½xᵀQx + bᵀx + c over x = Δq/unit.
        Q = 2.0 * (M.T @ M) + self._regularization
        minus_b = (t @ M) * (2.0 / unit)
        lo, hi = self.joint_limits.step_bounds(q, period)
        self._lo, self._hi = lo, hi
        self._closed_in = False
        close_in = self._skip_close_in == 0
        if not close_in:
            self._skip_close_in -= 1
        radii = self._radii(rows, tolerance_scale, period, close_in=close_in)
        terms = _TickTerms(rows, radii, tolerance_scale, unit, M, t, tt, C, d)
        report = self._Optimise(terms, Q, minus_b, lo, hi)
        if not self._closed_in:
            return report
        if report.moves:
            self._close_in_backoff = 0
            return report
        # Closing in left no step it would take (no step at all, or one the objective rates
        # worse than standing still): then the error need only not grow, as without it.
        first = report
        terms = terms._replace(radii=self._radii(rows, tolerance_scale, period, close_in=False))
        report = self._Optimise(terms, Q, minus_b, lo, hi)
        self._skip_close_in = self._close_in_backoff
        self._close_in_backoff = min(2 * self._close_in_backoff or 1, MAX_CLOSE_IN_BACKOFF)
        return replace(  # the tick's cost is both attempts'
            report,
            solve_time_us=first.solve_time_us + report.solve_time_us,
            solver_called=first.solver_called or report.solver_called,
        )

    def _radii(self, rows, scale, period, *, close_in: bool) -> list:
        """Each slot's :meth:`_bound_radius` this tick."""
        return [
            self._bound_radius(slot, r, scale, period, close_in)
            for slot, r in zip(self._slots, rows)
        ]

    def _Optimise(self, terms: _TickTerms, Q, minus_b, lo, hi) -> TickReport:
        """The step of the program with this tick's terms (``Q``, ``minus_b``: the objective
        in the program's units; ``lo``, ``hi``: the joint box, SI)."""
        rows, radii, unit, C, d, tt = (
            terms.rows,
            terms.radii,
            terms.unit,
            terms.C,
            terms.d,
            terms.tt,
        )
        inv_unit = 1.0 / unit
        start = time.perf_counter()
        if self._try_unconstrained(Q):
            # LAPACK's Cholesky solve: Q is symmetric; info > 0 says it is not positive definite.
            factor, x, info = dposv(Q, minus_b)
            report = None
            if info == 0:
                dq = x * unit
                violated = self._violated_rows(dq, C, d, radii, inv_unit, slack=0.0)
                if violated[0] or violated[1]:
                    report = self._active_set_step(factor, x, start, terms, violated)
                else:  # inside every bound and the box: the objective's own minimiser
                    elapsed_us = (time.perf_counter() - start) * 1e6
                    report = self._finish(dq, elapsed_us, terms, strict=True, bound_active=False)
            if report is not None:
                self._unconstrained_backoff = 0
                return report
            self._skip_unconstrained = self._unconstrained_backoff
            self._unconstrained_backoff = min(
                2 * self._unconstrained_backoff or 1, MAX_UNCONSTRAINED_BACKOFF
            )

        self._objective_cost.UpdateCoefficients(Q, -minus_b, tt * inv_unit * inv_unit, True)
        for slot, r, (bound, _) in zip(self._slots, rows, radii):
            self._write_bound(slot, r, bound, inv_unit)
        self._box_bounds.set_bounds(lo * inv_unit, hi * inv_unit)
        try:
            self._solver.Solve(self.prog, None, self._options, self._result)
        except RuntimeError as e:  # a solver that throws must not take the robot with it
            return self._SolverHold(Status.SOLVER_FAILED, (), f"solver error: {e}")
        solve_us = (time.perf_counter() - start) * 1e6
        outcome = self._result.get_solution_result()
        if outcome != SolutionResult.kSolutionFound:
            if outcome in _INFEASIBLE:
                culprits = self._violated_at_zero(C, d, radii, inv_unit)
                return self._SolverHold(
                    Status.INFEASIBLE,
                    culprits,
                    f"no step satisfies every bound; {list(culprits)} cannot be met from here",
                    solve_us=solve_us,
                )
            return self._SolverHold(
                Status.SOLVER_FAILED,
                (),
                f"{self.solver_name} returned {outcome.name}",
                solve_us=solve_us,
            )
        dq = self._result.get_x_val() * unit
        return self._check(dq, solve_us, terms)

    def _active_set_step(self, factor, x0, start, terms, violated) -> TickReport | None:
        """The optimum when the bounds x₀ violates are the active ones (module docstring).

        ``violated`` is :meth:`_violated_rows` of x₀. Holds the violated linear rows at equality
        (rows whose multiplier has the wrong sign leave, rows the step still violates join, up
        to :data:`MAX_ACTIVE_SET_ITERATIONS` times) or, when one norm bound alone is violated,
        puts the bound's error on its sphere (:mod:`vf_drake.active_set`). Returns the step's
        report if the multipliers have an active bound's sign and every bound and the box hold
        within :data:`ACTIVE_SET_SLACK` of ``bound_tolerance`` (KKT: the program's optimum),
        else None — the solver
        decides.
        """
        unit, C, d = terms.unit, terms.C, terms.d
        inv_unit = 1.0 / unit
        on_bound = ACTIVE_SET_SLACK * self.safety.bound_tolerance * inv_unit
        active, spheres = violated
        if spheres:
            if active or len(spheres) > 1:
                return None
            slot, bound = spheres[0]
            a, b = slot.start, slot.stop
            step = SphereStep(factor, x0, C[a:b], d[a:b] * inv_unit, bound * inv_unit)
            if step is None:
                return None
            return self._accept(step[0] * unit, start, terms)[0]
        # A primal active-set iteration: rows with a multiplier of the wrong sign leave the set,
        # rows the step still violates join it.
        for _ in range(MAX_ACTIVE_SET_ITERATIONS):
            if not active:
                return None
            keys = list(active)
            values = [active[k] for k in keys]
            A = np.array([row for row, _, _ in values])
            held = np.array([g for _, g, _ in values])
            step = EqualityStep(factor, x0, A, held)
            if step is None:
                return None
            x, nu = step
            # The rows held must be on their bounds, to rounding relative to their terms: an
            # ill-conditioned Q can stop the step short of them (inside, so feasible, but not
            # the optimum the signs certify).
            scale = np.abs(A) @ np.abs(x) + np.abs(held)
            if np.any(np.abs(A @ x - held) > on_bound + ON_BOUND_RELATIVE * scale):
                return None
            # An upper row's multiplier is −ν, a lower row's +ν; both must be ≥ 0.
            wrong = [k for k, (_, _, side), v in zip(keys, values, nu.tolist()) if side * v > 0]
            if wrong:
                for k in wrong:
                    del active[k]
                continue
            report, (more, spheres) = self._accept(x * unit, start, terms)
            if not more and not spheres:
                return report
            more = {k: v for k, v in more.items() if k not in active}
            if spheres or not more:
                return None  # a ball left, or a row held at equality is not (rounding)
            active.update(more)
        return None

    def _accept(self, dq, start, terms) -> tuple[TickReport | None, tuple]:
        """An active-set step dq (SI) checked: ``(report, left)``.

        ``left`` is what dq leaves beyond :data:`ACTIVE_SET_SLACK` of ``bound_tolerance`` (a
        :meth:`_violated_rows` result); ``report`` is the step's, or None if it leaves anything
        or fails the residual check. Within the slack of a joint limit the step is clipped onto
        it (it must not creep past), and the rows are checked again at the step returned.
        """
        tolerance = self.safety.bound_tolerance
        slack = ACTIVE_SET_SLACK * tolerance
        C, d, radii, inv_unit = terms.C, terms.d, terms.radii, 1.0 / terms.unit
        left = self._violated_rows(dq, C, d, radii, inv_unit, slack=slack)
        if left[0] or left[1]:
            return None, left
        lo, hi = self._lo, self._hi
        if float(np.maximum(lo - dq, dq - hi).max()) > 0.0:
            # The clip moves the rows by rounding: at the step returned they must hold as a
            # solver's step must, within bound_tolerance.
            dq = np.clip(dq, lo, hi)
            left = self._violated_rows(dq, C, d, radii, inv_unit, slack=tolerance, box=False)
            if left[0] or left[1]:
                return None, left
        elapsed_us = (time.perf_counter() - start) * 1e6
        return self._finish(dq, elapsed_us, terms, strict=True, bound_active=True), left

    def _violated_rows(
        self, dq, C, d, radii, inv_unit, *, slack=None, box: bool = True
    ) -> tuple[dict, list]:
        """The bounds and joint-box rows the step dq (SI, shape (n,)) leaves by more than a slack.

        ``slack`` (m or rad) applies to every bound and the box; None means each bound's own
        tolerance (``radii``) and ``bound_tolerance`` for the box — what a solver's step may
        miss by. Returns ``(rows, spheres)``: ``rows`` maps a linear row (an interval row, a
        facet, a joint of the box) to ``(a, g, side)`` — the row a (n,) and value g of
        ``a x = g`` in the program's units (x = Δq · ``inv_unit``), on the side it left (+1
        above, −1 below); ``spheres`` lists the ``(slot, radius)`` of the violated norm bounds.
        ``box=False`` leaves the joint box out (the caller tested it). A non-finite step leaves
        nothing here: :meth:`_finish` refuses it.
        """
        e = C @ dq + d
        values = e.tolist()  # Python floats: a few rows are cheaper one by one than as arrays
        found = {}
        spheres = []
        for index, (slot, (bound, tolerance)) in enumerate(zip(self._slots, radii)):
            kind = slot.kind
            if kind == "none":
                continue
            s = tolerance if slack is None else slack
            a, b = slot.start, slot.stop
            if kind == "cone":
                if math.hypot(*values[a:b]) > bound + s:
                    spheres.append((slot, bound))
            elif kind == "interval":
                lo, hi = bound
                if slot.dim == 1:
                    rows = ((0, values[a], lo, hi),)
                else:
                    rows = zip(range(slot.dim), values[a:b], lo.tolist(), hi.tolist())
                for i, v, lo_i, hi_i in rows:
                    if v > hi_i + s:
                        found[index, i] = (C[a + i], (hi_i - d[a + i]) * inv_unit, 1.0)
                    elif v < lo_i - s:
                        found[index, i] = (C[a + i], (lo_i - d[a + i]) * inv_unit, -1.0)
            else:
                over = slot.facets @ e[a:b]
                for j in np.flatnonzero(over > bound + s).tolist():
                    facet = slot.facets[j]
                    found[index, j] = (facet @ C[a:b], (bound - facet @ d[a:b]) * inv_unit, 1.0)
        s = self.safety.bound_tolerance if slack is None else slack
        lo, hi = self._lo, self._hi
        if box and float(np.maximum(lo - dq, dq - hi).max()) > s:  # rows only when one is out
            eye = self._eye
            for j in np.flatnonzero(dq > hi + s).tolist():
                found["box", j] = (eye[j], hi[j] * inv_unit, 1.0)
            for j in np.flatnonzero(dq < lo - s).tolist():
                found["box", j] = (eye[j], lo[j] * inv_unit, -1.0)
        return found, spheres

    def _bound_names(self, violated) -> list[str]:
        """The fixtures of the bounds in ``violated`` (a :meth:`_violated_rows` result), in the
        program's order; the joint box is not a fixture."""
        rows, spheres = violated
        bad = {key[0] for key in rows if key[0] != "box"}
        bad |= {self._slots.index(slot) for slot, _ in spheres}
        return [self._slots[i].fixture.name for i in sorted(bad)]

    def _SolverHold(
        self, status: Status, fixtures: tuple, message: str, *, residual=0.0, solve_us=0.0
    ) -> TickReport:
        """A hold decided once the solver ran: its call failed, or its step was refused."""
        return TickReport(
            status,
            fixtures,
            message,
            self._zero_step(),
            residual,
            solve_us,
            solver_called=True,
            bound_active=True,
        )

    def _zero_step(self) -> np.ndarray:
        # A fresh array per hold: a report's step is read-only and shared.
        return np.zeros(self.num_joints)

    def _try_unconstrained(self, Q) -> bool:
        """Whether to try the objective's own minimiser this tick (backoff and conditioning)."""
        if not self.unconstrained_first:
            return False
        if self._skip_unconstrained > 0:
            self._skip_unconstrained -= 1
            return False
        return self._min_regularization > MIN_CONDITIONING * float(Q.diagonal().max())

    def _bound_radius(self, slot, r, scale, period, close_in: bool):
        """One slot's bound this tick, in SI, and the violation the check accepts.

        Returns ``(bound, tolerance)``: ``bound`` is ``(lo, hi)`` for an interval, the radius
        for a norm bound, None for a fixture without one. Outside its tolerance an
        ``"approach"`` fixture's bound is its current error, less its
        :meth:`~vf_drake.fixtures.base.Fixture.recovery_step` with ``close_in`` (then
        ``_closed_in`` is set): a bound at the current error lets the kinematics' second-order
        term ratchet the error out a little every tick the bound is active. There the check
        accepts only 1 % of ``bound_tolerance``, so solver slack cannot ratchet it either.
        Inside its interval, a fixture with ``approach_time`` τ > h keeps 1 − h/τ of each
        row's gap: lo + (1 − h/τ)(d − lo) ≤ e ≤ hi − (1 − h/τ)(hi − d).
        """
        tol = self.safety.bound_tolerance
        kind = slot.kind
        if kind == "none":
            return None, tol
        fixture = slot.fixture
        if scale != 1.0 and not fixture.relaxes:
            scale = 1.0
        d = r.bound_offset
        approach = fixture.recovery == "approach"
        if kind == "interval":
            if fixture.bound_kind == "interval":
                lo, hi = fixture.interval()
                # Relaxing widens the on-plane band (hi) but never lets the plane be crossed.
                hi = hi * scale
            else:
                hi = fixture.tolerance * scale
                lo = -hi
            if slot.dim == 1:  # the common case, in Python floats: no small-array overhead
                d0 = float(d[0])
                if approach and not lo <= d0 <= hi:
                    step = self._recovery_step(fixture, max(lo - d0, d0 - hi), period, close_in)
                    return (min(lo, d0 + step), max(hi, d0 - step)), RATCHET_FRACTION * tol
                return fixture.approach_limits(lo, hi, d0, period), tol
            if slot.interval != (lo, hi):  # the fixture's interval changed: new rows
                slot.interval = (lo, hi)
                slot.lo_rows, slot.hi_rows = np.full(slot.dim, lo), np.full(slot.dim, hi)
                slot.lo_rows.flags.writeable = slot.hi_rows.flags.writeable = False
            lo_rows, hi_rows = slot.lo_rows, slot.hi_rows
            recovering = approach and (float(d.min()) < lo or float(d.max()) > hi)
            if recovering:  # a row outside may not get further out
                excess = max(lo - float(d.min()), float(d.max()) - hi)
                step = self._recovery_step(fixture, excess, period, close_in)
                lo_rows, hi_rows = np.minimum(lo_rows, d + step), np.maximum(hi_rows, d - step)
            keep = kept_gap(fixture.approach_time, period)
            if keep:  # a damped approach for the rows inside, row by row
                lo_rows, hi_rows = damped_limits(lo, hi, d, keep, lo_rows, hi_rows)
            return (lo_rows, hi_rows), (RATCHET_FRACTION * tol if recovering else tol)
        radius = fixture.tolerance * scale
        if kind == "cone":
            current = math.sqrt(float(d @ d))
        else:
            current = float((slot.facets @ d).max())
        if approach and current > radius:
            # The capture test takes the error's size, as the objective's does, not a facet's.
            size = current if kind == "cone" else math.sqrt(float(d @ d))
            step = self._recovery_step(fixture, size - radius, period, close_in)
            return max(radius, current - step), RATCHET_FRACTION * tol
        return radius, tol

    def _recovery_step(self, fixture, excess: float, period: float, close_in: bool) -> float:
        """How far (SI) a bound ``excess`` outside its tolerance closes in this step (≥ 0)."""
        if not close_in:
            return 0.0
        step = fixture.recovery_step(excess, period)
        if step > 0.0:
            self._closed_in = True
        return step

    @staticmethod
    def _write_bound(slot, r, bound, inv_unit) -> None:
        """Writes one slot's bound (from :meth:`_bound_radius`) into the program."""
        kind = slot.kind
        if kind == "none":
            return
        C, d = r.bound_matrix, r.bound_offset
        if kind == "interval":
            lo, hi = bound
            if slot.dim == 1:
                d0 = float(d[0])
                slot.lb[0] = (lo - d0) * inv_unit
                slot.ub[0] = (hi - d0) * inv_unit
                slot.evaluator.UpdateCoefficients(C, slot.lb, slot.ub)
            else:
                slot.evaluator.UpdateCoefficients(C, (lo - d) * inv_unit, (hi - d) * inv_unit)
        elif kind == "cone":
            slot.A[1:] = C
            slot.b[0] = bound * inv_unit
            slot.b[1:] = d * inv_unit
            slot.evaluator.UpdateCoefficients(slot.A, slot.b)
        else:
            slot.evaluator.UpdateCoefficients(
                slot.facets @ C, slot.neg_inf, (bound - slot.facets @ d) * inv_unit
            )

    def _near_singular(self, rows) -> tuple:
        limit = self.safety.min_singular_value
        if limit <= 0:
            return ()
        limit2 = limit * limit
        bad = []
        for slot, r in zip(self._slots, rows):
            C = r.bound_matrix
            k = C.shape[0]
            if k == 0 or not slot.fixture.checks_rank:
                continue
            if k == 1:
                row = C[0]
                smallest = float(row @ row)
            elif k == 2:
                (a, b), (_, c) = (C @ C.T).tolist()
                smallest = 0.5 * (a + c) - math.hypot(0.5 * (a - c), b)
            else:
                G = C @ C.T
                trace, det = _trace_det3(G)
                # σ_min² ≥ det(G)/trace(G)^(k−1): a cheap sufficient test before the exact one.
                if trace > 0 and det >= limit2 * trace * trace:
                    continue
                smallest = np.linalg.eigvalsh(G)[0]
            if smallest < limit2:
                bad.append(slot.fixture.name)
        return tuple(bad)

    def _violated_at_zero(self, C, d, radii, inv_unit) -> tuple:
        """Fixtures whose bound already excludes Δq = 0: the ones a hold is blamed on."""
        culprits = self._bound_names(
            self._violated_rows(np.zeros(self.num_joints), C, d, radii, inv_unit)
        )
        return tuple(culprits or [s.fixture.name for s in self._bounded])

    def _check(self, dq, solve_us, terms) -> TickReport:
        """Checks the solver's step dq (SI) against the box, every bound and the objective.

        The step may miss a bound by its tolerance (``radii``) and the box by
        ``bound_tolerance``; a miss beyond them, a non-finite step or an objective residual
        worse than standing still holds the robot.
        """
        radii, unit, C, d = terms.radii, terms.unit, terms.C, terms.d
        # NaN fails the comparison, so a non-finite step is caught here too.
        outside = float(np.maximum(self._lo - dq, dq - self._hi).max())
        if not outside <= self.safety.bound_tolerance:
            return self._SolverHold(
                Status.SOLUTION_TOO_LARGE,
                ("joint_limits",),
                "the solver's step is not finite or leaves the joint position/rate box",
                solve_us=solve_us,
            )
        if outside > 0.0:
            # Within tolerance of the box, the step is projected onto it: the solver's slack
            # must not let a joint creep past its limit tick after tick. Bounds are checked after.
            np.clip(dq, self._lo, self._hi, out=dq)
        rows, spheres = self._violated_rows(dq, C, d, radii, 1.0 / unit, box=False)
        if rows or spheres:
            violated = self._bound_names((rows, spheres))
            return self._SolverHold(
                Status.BOUND_VIOLATED,
                tuple(violated),
                f"the solver's step violates the bounds of {violated} by more than "
                f"{self.safety.bound_tolerance:g}",
                residual=norm3(terms.M @ dq - terms.t),
                solve_us=solve_us,
            )
        return self._finish(dq, solve_us, terms, strict=False, bound_active=True)

    def _finish(self, dq, solve_us, terms, *, strict: bool, bound_active: bool):
        """The report of a step dq (SI) that holds every bound: the residual check, then OK.

        ``strict`` is for the steps found without the solver: one that fails the check gives
        None ("call the solver"); the solver's step holds the robot instead.
        """
        residual = norm3(terms.M @ dq - terms.t)
        # The slack (1e-3 of the unit of motion) absorbs the solver's optimality gap. NaN
        # fails the comparison, and the step's own norm catches a non-finite step that the
        # objective does not see.
        limit = self.safety.max_residual_ratio * math.sqrt(terms.tt) + 1e-3 * terms.unit
        if not (residual <= limit and math.isfinite(float(dq @ dq))):
            if strict:
                return None
            worst = max(
                zip(self._slots, terms.rows),
                key=lambda sr: norm3(sr[1].objective_matrix @ dq - sr[1].objective_target),
            )[0]
            return self._SolverHold(
                Status.RESIDUAL_TOO_LARGE,
                (worst.fixture.name,),
                f"objective residual {residual:.3g} exceeds what standing still gives",
                residual=residual,
                solve_us=solve_us,
            )
        relaxed = terms.tolerance_scale > 1.0
        return TickReport(
            Status.RELAXED if relaxed else Status.OK,
            (),
            _relaxed_message(terms.tolerance_scale) if relaxed else "",
            dq,
            residual,
            solve_us,
            solver_called=not strict,
            bound_active=bound_active,
        )


def _trace_det3(G) -> tuple[float, float]:
    """The trace and determinant of a 3×3 matrix."""
    # In Python floats: indexing a 3×3 array entry by entry costs more than the arithmetic.
    (a, b, c), (d, e, f), (g, h, i) = G.tolist()
    return a + e + i, a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _relaxed_message(scale: float) -> str:
    """A relaxed tick's message: the factor on the tolerances."""
    return (
        f"the user relaxes the fixtures: tolerances × {scale:g} (safety.relax_scale), speed "
        "caps as they are"
    )


def _squares(x: np.ndarray) -> float:
    """Σ x², over every entry: NaN, inf, or inf by overflow for entries ≳ 1e154."""
    return float(np.vdot(x, x))


def _finite_rows(r: FixtureRows) -> bool:
    return math.isfinite(
        _squares(r.objective_matrix)
        + _squares(r.objective_target)
        + _squares(r.bound_matrix)
        + _squares(r.bound_offset)
    )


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
