"""Part (b) of the benchmark: the full controller tick in every shipped scenario, at 1 kHz.

Each scenario of ``diagrams/`` is simulated briefly, as ``vf-drake simulate`` would, with the
control period forced to 1 ms. The controller logs its own tick time (kinematics of every task
frame, fixture rows, program update, solve, safety checks; the ``tick_time_us`` of the status
port) at every tick; the median and p99 are taken after the first ticks (the warm-up), overall
and per phase (suturing's substeps differ in their fixtures). The real-time factor is simulated
time over wall time of the whole simulation — the diagram's other systems and the loggers
included; ``controller_share`` is the fraction of that wall time spent in controller ticks.

``plant_step_us`` is the cost of one simulated millisecond of the dynamic plant alone (its
servo feedforward and the SceneGraph included), driven by the command the run logged: the floor
under every simulated step, whatever the controller costs — ``plant_real_time_factor`` is the
real-time factor a free controller and surgeon would leave.

``back_to_back_median_us`` replays the logged ticks (measured q, user input, validity, phase)
through the controller's problem one after another, with nothing in between: the tick's cost
with warm caches. Inside the simulation the plant's step runs between ticks and evicts them, so
the in-loop tick (``median_us``, the figure the targets use) costs about twice as much.
``mixed_tick_us`` and ``mixed_plant_step_us`` replay the ticks with one step of the plant
alone after each: what the two cost each other, without the rest of the diagram.
"""

import time
from pathlib import Path

import numpy as np

from vf_drake.bench.setup import PERIOD, TimingStats
from vf_drake.errors import VfDrakeError, first_line

#: Ticks replayed with the plant's steps between them (``mixed_tick_us``): enough for a median.
MIXED_TICKS = 3000


def ScenarioPaths(directory) -> list:
    """The scenario files of ``directory`` (``*.yaml``), sorted by name."""
    return sorted(Path(directory).glob("*.yaml"))


def MeasureScenarioTicks(
    paths,
    *,
    duration: float,
    full_multiphase: bool,
    warmup_ticks: int,
    progress=print,
) -> dict:
    """Simulates each scenario once and returns its tick statistics, by scenario name.

    Args:
        paths: Scenario files.
        duration: Simulated seconds per scenario (at most the scenario's own duration).
        full_multiphase: Simulate scenarios with several phases for their whole duration, so
            that every phase (e.g. every suturing substep) is reached.
        warmup_ticks: Ticks at the start left out of the statistics.
        progress: Called with one line per scenario.

    Returns:
        ``{name: {"median_us", "p99_us", "back_to_back_median_us", "mixed_tick_us",
        "mixed_plant_step_us", "real_time_factor",
        "simulated_s", "wall_s",
        "ticks", "solve_median_us", "bound_active_share", "solver_call_share", "controller_share",
        "plant_mode", "holds",
        "phases": {phase: {"median_us", "p99_us", "ticks"}}}}``; a scenario that does not load
        or run gives ``{"error": msg}``.
    """
    from vf_drake.scenario import LoadScenario
    from vf_drake.simulation import RunScenario

    results = {}
    for path in paths:
        name = Path(path).stem
        try:
            scenario = LoadScenario(path, control_period=PERIOD)
            multiphase = _NumPhases(path) > 1
            if not (full_multiphase and multiphase):
                scenario.duration = min(scenario.duration, duration)
            start = time.perf_counter()
            run = RunScenario(scenario, trials=1, progress=False)
            wall = time.perf_counter() - start
        except (VfDrakeError, RuntimeError, ValueError) as e:
            message = first_line(e)
            results[name] = {"error": message}
            progress(f"  ticks {name:<28} skipped: {message}")
            continue
        results[name] = _TickStats(run, scenario, warmup_ticks, wall)
        r = results[name]
        progress(
            f"  ticks {name:<28} median {r['median_us']:7.1f} µs  p99 {r['p99_us']:8.1f} µs  "
            f"real-time factor {r['real_time_factor']:5.2f}  ({r['simulated_s']:g} s simulated)"
        )
    return results


def _NumPhases(path) -> int:
    """How many phases the scenario's task has (builds its task once, without simulating)."""
    from vf_drake.diagram import MakeControlModel
    from vf_drake.scenario import LoadScenario
    from vf_drake.tasks import MakeTask, TaskContext

    scenario = LoadScenario(path)
    model = MakeControlModel(scenario)
    context = TaskContext(model.plant, model.q0, model.task_frames, scenario.surgeon)
    return len(MakeTask(scenario.task, context).phases())


def _TickStats(run, scenario, warmup_ticks: int, build_and_run_wall: float) -> dict:
    log = run.logs[0]
    tick_us = log.status[:, 2]
    solve_us = log.status[:, 3]
    ran = tick_us > 0  # the first log row precedes the first tick
    keep = ran.copy()
    keep[np.flatnonzero(ran)[:warmup_ticks]] = False
    if not np.any(keep):  # a run too short for its warm-up: keep what there is
        keep = ran
    overall = TimingStats(tick_us[keep])
    names = log.meta.get("phases", [])
    phases = {}
    for index in np.unique(log.phase[keep]).astype(int):
        name = names[index] if 0 <= index < len(names) else str(index)
        stats = TimingStats(tick_us[keep & (log.phase == index)])
        phases[name] = {
            "median_us": stats["median_us"],
            "p99_us": stats["p99_us"],
            "ticks": stats["samples"],
        }
    wall = run.wall_time[0]
    codes = log.status[ran, 0].astype(int)
    return {
        "median_us": overall["median_us"],
        "p99_us": overall["p99_us"],
        "real_time_factor": scenario.duration / wall,
        "simulated_s": scenario.duration,
        "wall_s": wall,
        "build_and_run_wall_s": build_and_run_wall,
        "ticks": overall["samples"],
        "solve_median_us": TimingStats(solve_us[keep])["median_us"],
        # Ticks whose step is not the objective's own minimiser, and those the solver ran on.
        "bound_active_share": float(np.mean(log.status[keep, 5])),
        "solver_call_share": float(np.mean(log.status[keep, 4])),
        # Where the wall time goes: the controller's ticks against everything else.
        "controller_share": float(np.sum(tick_us[ran])) * 1e-6 / wall,
        "plant_mode": scenario.plant.mode,
        "holds": int(np.sum(codes > 1)),
        "phases": phases,
        "back_to_back_median_us": _ReplayBackToBack(run, keep),
        **_PlantAlone(scenario, log),
        **_Mixed(run, scenario, keep),
    }


def _PlantAlone(scenario, log) -> dict:
    """``{"plant_step_us", "plant_real_time_factor"}`` of the dynamic plant alone, driven by
    the logged set-point; ``{}`` for a kinematic robot (a feedthrough: no plant to step)."""
    alone = _PlantAloneSimulator(scenario, log)
    if alone is None:
        return {}
    simulator, t, _ = alone
    start = time.perf_counter()
    simulator.AdvanceTo(t[-1])
    wall = time.perf_counter() - start
    return {
        "plant_step_us": wall / (t[-1] - t[0]) * 1e3,  # µs of wall time per simulated ms
        "plant_real_time_factor": (t[-1] - t[0]) / wall,
    }


def _Mixed(run, scenario, keep) -> dict:
    """``{"mixed_tick_us", "mixed_plant_step_us"}``: the medians of the logged ticks ``keep``
    (the first :data:`MIXED_TICKS`) replayed with one step of the plant alone after each —
    what the plant and the controller cost each other, without the rest of the diagram;
    ``{}`` for a kinematic robot."""
    log = run.logs[0]
    alone = _PlantAloneSimulator(scenario, log)
    if alone is None:
        return {}
    simulator, t, first = alone
    controller = run.simulations[0].controller
    ticks, steps = [], []
    for i in range(1, len(t)):
        k = first[i - 1]
        timed = bool(keep[k])
        if timed:
            start = time.perf_counter()
            _Replay(controller.problem, log, k, controller.control_period)
            ticks.append(time.perf_counter() - start)
        start = time.perf_counter()
        simulator.AdvanceTo(t[i])
        if timed:
            steps.append(time.perf_counter() - start)
        if len(ticks) >= MIXED_TICKS:
            break
    return {
        "mixed_tick_us": TimingStats(np.array(ticks) * 1e6)["median_us"],
        "mixed_plant_step_us": TimingStats(np.array(steps) * 1e6)["median_us"],
    }


def _PlantAloneSimulator(scenario, log):
    """(an initialised Simulator of the dynamic plant alone, driven by the logged set-point;
    the logged times without repeats; the log row of each) — None for a kinematic robot or a
    log too short."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from vf_drake.diagram import AddSimulatedRobot

    if scenario.plant.mode != "dynamic":
        return None
    t, first = np.unique(log.t, return_index=True)  # the first tick may be logged twice
    if len(t) < 2:
        return None
    q_cmd = log.q_cmd[first]
    setpoint = np.hstack((q_cmd, np.gradient(q_cmd, t, axis=0)))
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, setpoint.T)))
    _, _, plant = AddSimulatedRobot(builder, scenario, source.get_output_port(), q_cmd.shape[1])
    simulator = Simulator(builder.Build())
    plant.SetPositions(
        plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), log.q[0]
    )
    simulator.Initialize()
    return simulator, t, first


def _Replay(problem, log, k: int, period: float) -> None:
    """The logged tick ``k`` through the controller's problem (measured q, user input,
    validity, phase)."""
    problem.Solve(
        log.q[k],
        log.user_input[k],
        period,
        phase=int(log.phase[k]),
        input_valid=bool(log.input_valid[k]),
    )


def _ReplayBackToBack(run, keep) -> float:
    """The median time (µs) of the logged ticks ``keep`` replayed through the controller's
    problem back to back, in order (curve searches and the solver backoff carry over)."""
    controller = run.simulations[0].controller
    times = []
    for k in np.flatnonzero(keep):
        start = time.perf_counter()
        _Replay(controller.problem, run.logs[0], k, controller.control_period)
        times.append((time.perf_counter() - start) * 1e6)
    return TimingStats(times)["median_us"]
