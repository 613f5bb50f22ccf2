"""Part (a) of the benchmark: the paper's timing table, extended.

The paper (§22.3.1) solved the per-tick problem with 7 decision variables and 8, 16 and 32
constraints in 4.1, 7.2 and 14.3 ms on a Pentium IV. Here the same problem — the Steady Hand's 7
joints, a VF1 ball of radius ε on the tool tip — is built once per row count k ∈ {8, …, 256} and
representation, for each Drake solver that takes it, and timed over many ticks after a warm-up:

* ``polyhedral``: the ball as exactly k facets (``spread_sphere_facets(k)``);
* ``paper_sphere``: the paper's own n×m sphere (eq. 22.8) where it gives k distinct facets;
* ``exact``: the Lorentz cone — the same geometric bound, whatever k (shown on each row for
  comparison: it is the problem the k facets approximate).

Each tick is a different (q, V_user) sample, so bounds are active on some ticks and not on
others; the configurations take turns in blocks of ticks, so the machine's load falls on all
alike. Timed: ``FixtureProgram.Solve`` (coefficient update + solve + safety checks), and the
solver call alone (``report.solve_time_us``). The fixture rows are computed before timing. The
program's unconstrained first try is off here, so every tick times the solver.
"""

import os
import sys
import time

import numpy as np

from vf_drake.bench.setup import PERIOD, BallFixtures, BenchRobot, TimingStats
from vf_drake.polyhedra import circumradius, facets_for, spread_sphere_facets
from vf_drake.problem import VirtualFixtureProblem
from vf_drake.safety import Status

#: Constraint rows of the paper's table (8, 16, 32) and the extension.
CONSTRAINT_COUNTS = (8, 16, 32, 64, 128, 256)
#: The paper's average loop times (ms, Pentium IV 2.0 GHz) by number of constraints.
PAPER_MS = {8: 4.1, 16: 7.2, 32: 14.3}
#: The paper's n×m sphere (eq. 22.8) with exactly k distinct facets, where one exists (the
#: rows of even n repeat and are dropped; these are the roundest such n×m).
PAPER_SPHERES = {8: (4, 3), 16: (4, 7), 32: (8, 5), 128: (16, 9)}
#: The Drake solvers timed for each representation (OSQP cannot hold a cone).
SOLVERS = {
    "polyhedral": ("clarabel", "osqp", "scs"),
    "paper_sphere": ("clarabel", "osqp", "scs"),
    "exact": ("clarabel", "scs"),
}
#: Consecutive solves of one configuration before the next configuration's turn.
BLOCK = 10
#: Distinct (q, V_user) samples cycled through while timing.
NUM_SAMPLES = 64
#: The user's speed in the samples (m/s, rad/s): 10 µm and 0.1 mrad per tick at 1 kHz.
SAMPLE_SPEED = 0.01
SAMPLE_ANGULAR_SPEED = 0.1


def MakeSamples(robot: BenchRobot, count: int = NUM_SAMPLES, seed: int = 0) -> list:
    """Returns ``count`` (q, V_user, rows) ticks around q0 for the benchmark's ball problem.

    The stage moves the tip to a random point within ε of the ball's centre (the Steady Hand's
    stage translates the tip exactly), the roll joint turns a little, and the user pushes in a
    random direction at :data:`SAMPLE_SPEED`, so the bound is active on some ticks.
    ``rows`` are the fixture rows, computed here so that timing sees only the program.
    """
    rng = np.random.default_rng(seed)
    fixtures = BallFixtures(robot.frame, robot.p_WF0)
    problem = VirtualFixtureProblem(robot.plant, fixtures, joint_limits=robot.joint_limits)
    stage = [robot.plant.GetJointByName(n).position_start() for n in ("stage_x", "stage_y")]
    stage.append(robot.plant.GetJointByName("stage_z").position_start())
    roll = robot.plant.GetJointByName("tool_roll").position_start()
    tolerance = fixtures[0].tolerance
    samples = []
    for _ in range(count):
        q = robot.q0.copy()
        offset = _random_unit(rng) * tolerance * rng.uniform(0.0, 1.0) ** (1.0 / 3.0)
        q[stage] += offset
        q[roll] += rng.uniform(-0.05, 0.05)
        V = np.concatenate(
            (
                _random_unit(rng) * SAMPLE_ANGULAR_SPEED * rng.uniform(),
                _random_unit(rng) * SAMPLE_SPEED,
            )
        )
        kinematics = problem.FrameKinematics(q, robot.frame.name)
        rows = [f.compute_rows(kinematics, V, PERIOD) for f in fixtures]
        samples.append((q, V, rows))
    return samples


def MeasureSolveTable(
    robot: BenchRobot,
    *,
    warmup: int,
    repetitions: int,
    budget_s: float,
    counts=CONSTRAINT_COUNTS,
    progress=print,
) -> list:
    """Times every (row count, representation, solver) and returns the table's rows.

    The configurations are timed interleaved — a block of :data:`BLOCK` solves of each in
    turn, round after round — so that a change in the machine's load during the run falls on
    all of them alike rather than on whichever ran at the time.

    Args:
        robot: The benchmark robot.
        warmup: Untimed solves of each configuration before timing.
        repetitions: Timed solves per configuration (at most: the rounds stop once
            ``budget_s`` has passed, after at least two).
        budget_s: Wall-time budget of all the timed rounds together (s).
        counts: The constraint row counts.
        progress: Called with one line per configuration.

    Returns:
        One dict per configuration: ``constraints``, ``representation``, ``solver``,
        ``median_us``/``p99_us`` (FixtureProgram.Solve), ``solver_median_us``/
        ``solver_p99_us`` (the solver call), ``program_rows`` (rows in the program's fixture
        bounds; a cone of dimension 3 counts 4), ``facets`` and ``circumradius`` (the
        polyhedron's, or null), ``paper_sphere_nm``, ``repetitions``, ``ok_fraction`` (ticks
        that may move), ``max_violation`` (m: how far the step's linearised tip leaves the
        true ball; 0 means inside), ``max_violation_ratio`` (of ε) and ``paper_ms`` (the
        paper's time for this count, or null).
    """
    samples = MakeSamples(robot)
    configs = []
    for k in counts:
        shapes = {"polyhedral": spread_sphere_facets(k), "exact": None}
        if k in PAPER_SPHERES:
            shapes["paper_sphere"] = PAPER_SPHERES[k]
        for representation in ("polyhedral", "paper_sphere", "exact"):
            if representation in shapes:
                for solver in SOLVERS[representation]:
                    configs.append(
                        _Configuration(robot, k, representation, shapes[representation], solver)
                    )
    rounds = max(2, -(-repetitions // BLOCK))
    # OSQP prints "Polishing not needed" from C whenever no bound is active.
    with _SilencedStdout():
        for config in configs:
            for i in range(warmup):
                config.Solve(samples[i % len(samples)], timed=False)
        deadline = time.perf_counter() + budget_s
        for r in range(rounds):
            for config in configs:
                for b in range(BLOCK):
                    config.Solve(samples[(r * BLOCK + b) % len(samples)], timed=True)
            if r >= 1 and time.perf_counter() > deadline:
                break
    table = []
    for config in configs:
        row = config.Row()
        table.append(row)
        progress(
            f"  solve k={row['constraints']:<3d} {row['representation']:<12} "
            f"{row['solver']:<8} median {row['median_us']:8.1f} µs  p99 {row['p99_us']:8.1f} µs"
        )
    return table


class _Configuration:
    """One (k, representation, solver): its program and what its timed solves gave."""

    def __init__(self, robot, k, representation, shape, solver):
        self.k = k
        self.representation = representation
        self.shape = shape
        self.solver = solver
        self.polyhedral = representation != "exact"
        fixtures = BallFixtures(
            robot.frame,
            robot.p_WF0,
            representation="polyhedral" if self.polyhedral else "exact",
            facets=shape,
        )
        # The table times the solver, as the paper's does: no unconstrained shortcut.
        problem = VirtualFixtureProblem(
            robot.plant,
            fixtures,
            joint_limits=robot.joint_limits,
            solver=solver,
            unconstrained_first=False,
        )
        self.program = problem.programs[0]
        self.tolerance = fixtures[0].tolerance
        self.total_us, self.solver_us = [], []
        self.ok = 0
        self.worst = 0.0

    def Solve(self, sample, *, timed: bool) -> None:
        q, _, rows = sample
        start = time.perf_counter()
        report = self.program.Solve(rows, q, PERIOD)
        elapsed = (time.perf_counter() - start) * 1e6
        if not timed:
            return
        self.total_us.append(elapsed)
        self.solver_us.append(report.solve_time_us)
        if report.status in (Status.OK, Status.RELAXED):
            self.ok += 1
            ball = rows[0]
            e = ball.bound_matrix @ report.dq + ball.bound_offset
            self.worst = max(self.worst, float(np.linalg.norm(e)) - self.tolerance)

    def Row(self) -> dict:
        stats = TimingStats(self.total_us)
        solver_stats = TimingStats(self.solver_us)
        facets = facets_for(3, self.shape) if self.polyhedral else None
        violation = max(self.worst, 0.0)
        return {
            "constraints": self.k,
            "representation": self.representation,
            "solver": self.solver,
            "median_us": stats["median_us"],
            "p99_us": stats["p99_us"],
            "solver_median_us": solver_stats["median_us"],
            "solver_p99_us": solver_stats["p99_us"],
            "program_rows": self.program.num_constraint_rows,
            "facets": None if facets is None else len(facets),
            "circumradius": None if facets is None else circumradius(facets),
            "paper_sphere_nm": list(self.shape) if self.representation == "paper_sphere" else None,
            "repetitions": stats["samples"],
            "ok_fraction": self.ok / stats["samples"],
            "max_violation": violation,
            "max_violation_ratio": violation / self.tolerance,
            "paper_ms": PAPER_MS.get(self.k),
        }


def _random_unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


class _SilencedStdout:
    """Sends the process's C-level stdout (file descriptor 1) to /dev/null while active."""

    def __enter__(self):
        sys.stdout.flush()
        self._saved = os.dup(1)
        self._null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(self._null, 1)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        os.dup2(self._saved, 1)
        os.close(self._saved)
        os.close(self._null)
        return False
