"""``vf-drake bench``: solve and tick times, side by side with the peers, in one run.

Three parts (see each module):

(a) :mod:`vf_drake.bench.solve` — the paper's timing table (8, 16, 32 constraints with 7
    decision variables: 4.1, 7.2, 14.3 ms on a Pentium IV), extended to 64, 128, 256, polyhedral
    and exact, for each Drake solver that applies;
(b) :mod:`vf_drake.bench.ticks` — the full controller tick in every scenario of ``diagrams/``
    and the simulation's real-time factor at 1 kHz; :mod:`vf_drake.bench.lcm_loop` — the same
    tick with the robot in another process over LCM, at real time;
(c) :mod:`vf_drake.bench.peers` — vf_drake, Drake's ``DoDifferentialInverseKinematics`` and
    mink's ``solve_ik`` on the equivalent problem: time, ours/peer ratio (ours on each peer's
    own problem: no bound for DiffIK, the ball for mink), constraint violation.

Every figure is a median (and p99) over many repetitions after a warm-up; ``--quick`` takes few
repetitions and short runs (for the tests). The JSON layout::

    {"solve_table": [{"constraints", "representation", "solver", "median_us", "p99_us", ...}],
     "ticks": {SCENARIO: {"median_us", "p99_us", "real_time_factor", ...}},
     "lcm_loop": {SCENARIO: {PACING: {"median_us", "p99_us", "holds", "published", ...}}},
     "peers": {NAME: {"median_us", "ratio", "compared_with", "max_violation", ...}},
     "ours": {...}, "ours_polyhedral": {...}, "ours_free": {...}, "targets": {...},
     "machine": {...}}

Times are wall-clock µs on this machine; ``max_violation`` is in m.
"""

import json
import os
import platform
import sys
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from vf_drake.bench.setup import LoadBenchRobot

#: The BLAS/OpenMP thread settings recorded with the results.
THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


@dataclass(frozen=True)
class BenchSettings:
    """How long each part measures.

    Attributes:
        solve_warmup, solve_repetitions, solve_budget_s: Part (a): untimed solves and timed
            solves (at most) per configuration, and the wall-time budget of all the timed
            rounds (s).
        scenario_duration: Part (b): simulated seconds per scenario (s).
        full_multiphase: Part (b): simulate multi-phase scenarios for their whole duration.
        tick_warmup: Part (b): ticks left out at the start of each run.
        lcm_duration: Part (b) over LCM: seconds at real time per scenario (s).
        peer_ticks, peer_vertices, peer_spread, peer_warmup: Part (c): ticks per push
            direction, the farthest-vertex and spread directions, and untimed ticks.
    """

    solve_warmup: int
    solve_repetitions: int
    solve_budget_s: float
    scenario_duration: float
    full_multiphase: bool
    tick_warmup: int
    lcm_duration: float
    peer_ticks: int
    peer_vertices: int
    peer_spread: int
    peer_warmup: int


FULL = BenchSettings(100, 2000, 60.0, 3.0, True, 200, 3.0, 300, 4, 12, 200)
QUICK = BenchSettings(3, 20, 0.5, 0.2, False, 20, 0.3, 40, 1, 1, 5)


def RunBench(json_path=None, quick: bool = False, *, scenarios=None) -> int:
    """Runs the benchmark, prints its tables and writes the JSON; returns the exit status (0).

    Args:
        json_path: Write the results here (see the module docstring), or None.
        quick: Few repetitions and short runs (~a minute), for the tests.
        scenarios: Scenario files for part (b); every ``diagrams/*.yaml`` by default.
    """
    from vf_drake.bench.lcm_loop import MeasureLcmLoop
    from vf_drake.bench.peers import MeasurePeers
    from vf_drake.bench.report import FormatReport, Targets
    from vf_drake.bench.solve import MeasureSolveTable
    from vf_drake.bench.ticks import MeasureScenarioTicks, ScenarioPaths
    from vf_drake.cli import DIAGRAMS_DIR

    settings = QUICK if quick else FULL
    machine = MachineInfo()
    started = time.perf_counter()
    mode = " --quick" if quick else ""
    _progress(f"vf-drake bench{mode}: {machine['cpu']}, load {machine['load_average_start']}")
    robot = LoadBenchRobot()

    _progress("(a) solve table: 7 decision variables, VF1 ball of k constraint rows")
    solve_table = MeasureSolveTable(
        robot,
        warmup=settings.solve_warmup,
        repetitions=settings.solve_repetitions,
        budget_s=settings.solve_budget_s,
        progress=_progress,
    )

    _progress("(b) controller ticks per scenario at 1 kHz")
    paths = ScenarioPaths(DIAGRAMS_DIR) if scenarios is None else [Path(p) for p in scenarios]
    ticks = MeasureScenarioTicks(
        paths,
        duration=settings.scenario_duration,
        full_multiphase=settings.full_multiphase,
        warmup_ticks=settings.tick_warmup,
        progress=_progress,
    )

    _progress("(b) over LCM: the robot in another process, at real time")
    lcm_loop = MeasureLcmLoop(
        paths,
        duration=settings.lcm_duration,
        warmup_ticks=settings.tick_warmup,
        progress=_progress,
    )

    _progress("(c) peers on the equivalent problem")
    peers = MeasurePeers(
        robot,
        ticks=settings.peer_ticks,
        num_vertices=settings.peer_vertices,
        num_spread=settings.peer_spread,
        warmup=settings.peer_warmup,
        progress=_progress,
    )

    machine["load_average_end"] = _load_average()
    machine["bench_wall_s"] = time.perf_counter() - started
    results = {
        "solve_table": solve_table,
        "ticks": ticks,
        "lcm_loop": lcm_loop,
        "peers": peers["peers"],
        "peers_skipped": peers["skipped"],
        "peer_problem": peers["problem"],
        "ours": peers["ours"],
        "ours_polyhedral": peers["ours_polyhedral"],
        "ours_free": peers["ours_free"],
        "machine": machine,
        "quick": bool(quick),
    }
    results["targets"] = Targets(results)
    print(FormatReport(results))
    if json_path:
        path = Path(json_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(results, indent=2) + "\n")
        _progress(f"wrote {path}")
    return 0


def MachineInfo() -> dict:
    """CPU model, cores, Python and library versions, BLAS thread variables, load average."""
    versions = {}
    for package in ("drake", "numpy", "scipy", "mujoco", "mink", "qpsolvers", "daqp"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "cores_available": len(os.sched_getaffinity(0))
        if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        **versions,
        "threads_env": {name: os.environ.get(name) for name in THREAD_VARIABLES},
        "load_average_start": _load_average(),
    }


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _load_average():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
