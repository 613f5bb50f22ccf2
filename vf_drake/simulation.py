"""Run a scenario's trials: build, simulate with progress, log every tick, score.

An interrupted run (Ctrl-C, or an exception in the middle) still writes the log of every tick
simulated so far before the interruption propagates. Trials can run in parallel, one process
each (``jobs``): trial k's seed is seed + k either way, so the logs are the same.
"""

import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import Simulator

from vf_drake.diagram import BuildSimulation
from vf_drake.errors import ScenarioError, SimulationError, VfDrakeError, first_line
from vf_drake.kinematics import TaskFrameEvaluator, checked_positions, joint_names
from vf_drake.logs import ARRAYS, SaveLogs, TrialLog
from vf_drake.metrics import ComputeMetrics
from vf_drake.outputs import CheckWritable
from vf_drake.pacing import SpinPacer
from vf_drake.robot_systems import WarnIfNoiseDrifts, WarnIfServoRings
from vf_drake.scenario import check_trials

#: Simulated seconds between progress updates (and chances to stop cleanly).
CHUNK = 0.25


@dataclass
class RunResult:
    """What :func:`RunScenario` produced.

    Attributes:
        logs: One :class:`~vf_drake.logs.TrialLog` per trial.
        metrics: The metrics dict (the ``--metrics`` JSON).
        simulations: The built :class:`~vf_drake.diagram.Simulation` of each trial; of the
            first only when the trials ran in other processes (``jobs`` > 1).
        wall_time: Wall-clock seconds per trial.
    """

    logs: list
    metrics: dict
    simulations: list = field(default_factory=list)
    wall_time: list = field(default_factory=list)


class Kinematics:
    """``kinematics(frame, q)`` on the controller's plant, with one evaluator per frame."""

    def __init__(self, plant):
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._evaluators = {}

    def __call__(self, frame, q):
        evaluator = self._evaluators.get(frame.name)
        if evaluator is None:
            evaluator = self._evaluators[frame.name] = TaskFrameEvaluator(self._plant, frame)
        q = checked_positions(q, self._plant.num_positions())
        self._plant.SetPositions(self._context, q)
        return evaluator.Calc(self._context)


def RunScenario(
    scenario,
    *,
    trials: int | None = None,
    seed: int | None = None,
    input_source: str = "",
    meshcat=None,
    record: str | None = None,
    log_path: str | None = None,
    progress: bool | None = None,
    realtime_rate: float = 0.0,
    jobs: int = 1,
) -> RunResult:
    """Simulates the scenario's trials (trial k uses seed + k) and computes the metrics.

    Args:
        scenario: A loaded :class:`~vf_drake.scenario.Scenario`.
        trials, seed, input_source: Override the scenario's.
        meshcat: Draw in this Meshcat (trial 0 only), or None.
        record: With ``meshcat``, write a self-contained HTML replay of trial 0 here.
        log_path: Write the logs (.npz) here, also when interrupted.
        progress: Show a progress bar; by default when stderr is a terminal and the run is
            longer than a few seconds of simulated time.
        realtime_rate: Pace the simulation (1.0 = real time) for watching; 0 = as fast as
            possible. Always 1.0 with a real robot (plant mode ``lcm``), paced as
            ``plant.pacing`` says (:mod:`vf_drake.pacing`).
        jobs: Trials simulated at once, each in its own process (``spawn``ed), for runs of
            several trials; the logs are those of a serial run. Ignored (serial) with
            ``meshcat``, ``record`` or ``realtime_rate``. Tick times measured while trials share
            the cores are a loaded machine's.

    Raises:
        ScenarioError: ``trials`` or ``seed`` out of range (as a scenario's, see
            :func:`~vf_drake.scenario.check_trials`), or the trials' logs would need more than
            :data:`LOG_MEMORY_SHARE` of the machine's memory (checked before the first runs),
            or ``log_path`` or ``record`` cannot be written (checked before the run).
        ValueError: ``jobs`` is not an integer ≥ 1, ``realtime_rate`` is not finite and ≥ 0,
            or ``record`` is asked without ``meshcat`` (nothing would be recorded).
    """
    trials = scenario.trials if trials is None else trials
    seed = scenario.seed if seed is None else seed
    check_trials(_argument_error, trials, seed)
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"jobs must be an integer ≥ 1; got {jobs!r}")
    if not (math.isfinite(realtime_rate) and realtime_rate >= 0.0):
        raise ValueError(
            f"realtime_rate must be finite and ≥ 0 (0: as fast as possible); got {realtime_rate}"
        )
    if record and meshcat is None:
        raise ValueError("record needs a meshcat to record from (e.g. StartMeshcat())")
    CheckWritable("log_path", log_path)
    CheckWritable("record", record)
    if scenario.plant.mode == "lcm":
        realtime_rate = 1.0  # a real robot runs at real time, one trial after another
    parallel = jobs > 1 and trials > 1 and meshcat is None and not record and not realtime_rate
    total = trials * scenario.duration
    if progress is None:
        progress = sys.stderr.isatty() and total > 3.0
    bar = _progress_bar(total, scenario.name) if progress else None
    logs, simulations, wall = [], [], []
    try:
        if parallel:
            # Built here first: a scenario that does not build fails before any process starts,
            # and the metrics need its task and plant.
            simulations.append(BuildSimulation(scenario, seed=seed, input_source=input_source))
            _CheckLogMemory(simulations[0], scenario, trials, concurrent=min(jobs, trials))
            _WarnOfPlant(simulations[0], scenario)
            _RunInProcesses(
                scenario, seed, input_source, trials, min(jobs, trials), bar, logs, wall
            )
        for k in range(0 if parallel else trials):
            view = meshcat if k == 0 else None
            sim = BuildSimulation(scenario, meshcat=view, seed=seed + k, input_source=input_source)
            if k == 0:
                _CheckLogMemory(sim, scenario, trials, concurrent=1)
                _WarnOfPlant(sim, scenario)
            simulations.append(sim)
            start = time.perf_counter()
            try:
                log = _RunTrial(sim, scenario, seed + k, bar, view, record, realtime_rate)
            except _InterruptedError as e:
                logs.append(e.log)
                stopped = e.Stopped(scenario.plant.mode)
                if stopped:
                    raise SimulationError(
                        f"trial {k} (seed {seed + k}) {stopped}"
                    ) from e.__cause__
                raise e.__cause__ from None
            logs.append(log)
            wall.append(time.perf_counter() - start)
    except SimulationError as e:
        e.logs = logs  # filled by the time it reaches the caller (the parallel runs' finally)
        raise
    finally:
        if bar is not None:
            bar.close()
        if log_path and logs:
            SaveLogs(log_path, logs)
    kinematics = Kinematics(simulations[0].model.plant)
    controller = simulations[0].controller
    problem = controller.problem  # its fixtures: the task's and keep_clear's
    # Stepping from the command, the logged errors are the command's: score the robot's.
    robot_errors = None
    if controller.step_from == "command":
        robot_errors = [RobotFixtureErrors(problem, log) for log in logs]
    metrics = ComputeMetrics(
        scenario,
        logs,
        simulations[0].task,
        kinematics,
        problem.fixtures,
        problem.joint_limits,
        fixture_errors=robot_errors,
    )
    return RunResult(logs, metrics, simulations, wall)


def RobotFixtureErrors(problem, log) -> np.ndarray:
    """Each fixture's error (SI) at the robot's logged positions ``log.q``, tick by tick, in
    the tick's phase: shape (k, F), NaN where the robot was not read or a fixture is not in
    the phase. With ``step_from="command"`` the controller's own ``fixture_errors`` are those
    of the step's start, the command; these are the robot's (over LCM, its readings').

    The problem's tracking (a path's closest point) is followed along the log and reset
    before and after, so a run's problem is left as a new one.
    """
    problem.Reset()
    try:
        rows = [
            problem.Errors(q, phase=int(phase) if math.isfinite(phase) else -1)[0]
            for q, phase in zip(log.q, log.phase.tolist())
        ]
    finally:
        problem.Reset()
    return np.array(rows).reshape(log.ticks, len(problem.fixtures))


#: The largest share of the machine's memory a run's logs may need: a run that exhausts it dies
#: with every trial's log (and, on a real robot, stops commanding it mid-task).
LOG_MEMORY_SHARE = 0.5


def PhysicalMemory() -> int | None:
    """The machine's physical memory (bytes), or None where the OS does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def _CheckLogMemory(sim, scenario, trials: int, *, concurrent: int) -> None:
    """Refuses a run whose logs would need more than :data:`LOG_MEMORY_SHARE` of the memory.

    Every trial's log is kept (every tick, every signal: the metrics and ``--log`` read them),
    and a trial's log peaks at about 3× its size while Drake's log sink doubles its storage.

    Raises:
        ScenarioError: Naming the duration, the trials and the memory each would need.
    """
    memory = PhysicalMemory()
    if memory is None:
        return
    ticks = scenario.duration / scenario.control_period + 2
    per_trial = ticks * (sim.logger.get_input_port().size() + 1) * 8.0  # float64, and the time
    need = per_trial * (trials + 2 * concurrent)
    if need > LOG_MEMORY_SHARE * memory:
        raise ScenarioError(
            f"field 'duration': {trials} trial(s) of {scenario.duration:g} s at "
            f"{1.0 / scenario.control_period:g} Hz would log {need / 2**30:.3g} GiB, more than "
            f"{LOG_MEMORY_SHARE:.0%} of this machine's {memory / 2**30:.3g} GiB of memory "
            f"({per_trial / scenario.duration / 2**20:.3g} MiB per simulated second); run "
            "shorter or fewer trials"
        )


def _WarnOfPlant(sim, scenario) -> None:
    """Warns (once a run) of encoder noise that fixtures would drift with, and of a simulated
    servo that rings (see :func:`~vf_drake.robot_systems.WarnIfNoiseDrifts` and
    :func:`~vf_drake.robot_systems.WarnIfServoRings`)."""
    noise = scenario.noise.encoder
    if noise > 0 and sim.hardware is None and sim.controller.step_from == "measured":
        WarnIfNoiseDrifts(sim.controller.problem, sim.model.q0, noise, scenario.control_period)
    if scenario.plant.mode == "dynamic":
        WarnIfServoRings(sim.model.plant, sim.model.q0, scenario.plant.pd)


def _argument_error(name: str, message: str):
    raise ScenarioError(f"argument {name}: {message}")


def _RunInProcesses(scenario, seed, input_source, trials, jobs, bar, logs, wall) -> None:
    """Runs the trials in ``jobs`` processes; appends logs and wall times in trial order.

    On an interruption the logs of the trials already finished are in ``logs``.
    """
    # The scenario crosses as its own YAML (its pydrake schema types do not pickle).
    text = yaml_dump_typed(scenario, schema=type(scenario))
    source = getattr(scenario, "source_path", "")
    done = {}
    context = multiprocessing.get_context("spawn")
    executor = ProcessPoolExecutor(max_workers=jobs, mp_context=context)
    try:
        pending = {
            executor.submit(_TrialInProcess, text, source, seed + k, input_source): k
            for k in range(trials)
        }
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                k = pending.pop(future)
                log, seconds, failure = future.result()
                done[k] = (log, seconds)
                if failure:
                    raise SimulationError(f"trial {k} (seed {seed + k}) {failure}")
                if bar is not None:
                    bar.update(scenario.duration)
    finally:
        executor.shutdown(wait=False, cancel_futures=True)
        for k in sorted(done):
            logs.append(done[k][0])
            wall.append(done[k][1])


def _TrialInProcess(scenario_yaml: str, source_path: str, seed: int, input_source: str):
    """One trial in a worker process: ``(log, wall seconds, failure message or "")``."""
    from vf_drake.scenario import LoadScenarioText

    scenario = LoadScenarioText(scenario_yaml)
    scenario.source_path = source_path
    sim = BuildSimulation(scenario, seed=seed, input_source=input_source)
    start = time.perf_counter()
    try:
        log = _RunTrial(sim, scenario, seed, None, None, None, 0.0)
    except _InterruptedError as e:  # the partial log, and what stopped it
        cause = e.__cause__
        failure = e.Stopped(scenario.plant.mode) or f"failed: {type(cause).__name__}: {cause}"
        return e.log, time.perf_counter() - start, failure
    return log, time.perf_counter() - start, ""


def RaisedWhileStepping(error) -> bool:
    """Whether ``error`` is Drake's, raised while stepping (a C++ exception reaches Python as a
    RuntimeError), rather than an interruption or a fault of vf_drake's own."""
    return isinstance(error, RuntimeError) and not isinstance(error, VfDrakeError)


def StoppedBecause(error, plant_mode: str, t: float) -> str:
    """One line: when (``t``, s) a simulation stopped and Drake's reason (its first sentence),
    with a hint at the model when the dynamic plant's solver failed to converge."""
    reason = first_line(error).split(". ")[0].rstrip(".")
    hint = ""
    if plant_mode == "dynamic" and "converge" in reason:  # SAP's (or TAMSI's) failure
        hint = (
            " (the dynamic plant: check the robot and tool models' masses, inertias and "
            "damping, and plant.pd and plant.time_step)"
        )
    return f"stopped at t = {t:.6g} s: {reason}{hint}"


def StartContext(sim, seed: int, context=None):
    """A context of ``sim``'s Diagram (a :class:`~vf_drake.diagram.Simulation`) as a trial
    starts: its random sources seeded by ``seed``, the simulated robot (if any) and the
    controller's first command at the scenario's initial positions. For a Simulator of your
    own around ``sim.diagram``; initialize it before the first step.

    Given ``context`` (one of that Diagram's, already simulated), that one is reset in place
    and returned: its time, state and parameters to the Diagram's defaults, and the logger's
    log cleared (Drake keeps it apart from the state).
    """
    default = sim.diagram.CreateDefaultContext()
    if context is None:
        context = default
    else:
        context.SetTimeStateAndParametersFrom(default)
        sim.logger.FindMutableLog(context).Clear()
    sim.diagram.SetRandomContext(context, RandomGenerator(seed))
    q0 = sim.model.q0
    if sim.sim_plant is not None:
        sim.sim_plant.SetPositions(sim.sim_plant.GetMyMutableContextFromRoot(context), q0)
    sim.controller.SetInitialCommand(sim.controller.GetMyMutableContextFromRoot(context), q0)
    return context


def _RunTrial(sim, scenario, seed, bar, meshcat, record, realtime_rate) -> TrialLog:
    context = StartContext(sim, seed)
    simulator = Simulator(sim.diagram, context)
    if sim.hardware is not None and scenario.plant.pacing == "spin":
        simulator = SpinPacer(simulator, scenario.control_period, realtime_rate)
    else:
        simulator.set_target_realtime_rate(realtime_rate)
    recording = meshcat is not None and record and sim.visualizer is not None
    if recording:
        sim.visualizer.StartRecording()
    interrupted = None
    try:
        if sim.hardware is not None:  # the controller starts from the robot's own state
            sim.hardware.ReceiveFirstState(context, scenario.plant.first_state_timeout)
        simulator.Initialize()
        t = 0.0
        while t < scenario.duration - 1e-12:
            step = min(CHUNK, scenario.duration - t)
            simulator.AdvanceTo(t + step)
            t += step
            if bar is not None:
                bar.update(step)
    except BaseException as e:  # keep every tick simulated so far, then re-raise
        interrupted = e
    log = _ExtractLog(sim, context, scenario, seed)
    if interrupted is not None:
        log.meta["interrupted"] = type(interrupted).__name__
        raise _InterruptedError(log) from interrupted
    if recording:
        sim.visualizer.StopRecording()
        sim.visualizer.PublishRecording()
        Path(record).write_text(meshcat.StaticHtml())
    return log


class _InterruptedError(Exception):
    """Carries the partial log of an interrupted trial up to RunScenario."""

    def __init__(self, log):
        super().__init__("interrupted")
        self.log = log

    def Stopped(self, plant_mode: str) -> str:
        """:func:`StoppedBecause`'s line if Drake raised what stopped the trial, else ""."""
        cause = self.__cause__
        if not RaisedWhileStepping(cause):
            return ""
        return StoppedBecause(cause, plant_mode, float(self.log.t[-1]) if len(self.log.t) else 0.0)


def _ExtractLog(sim, context, scenario, seed) -> TrialLog:
    log = sim.logger.FindLog(context)
    rows = log.data().T
    data = {name: rows[:, columns].copy() for name, columns in sim.log_layout.items()}
    n = sim.model.plant.num_positions()
    state = data.pop("state")
    values = {
        "t": log.sample_times().copy(),
        "q": state[:, :n],
        "v": state[:, n:],
        **data,
    }
    for name in ("input_valid", "phase"):
        values[name] = values[name][:, 0] if values[name].ndim == 2 else values[name]
    controller = sim.controller
    meta = {
        "scenario": scenario.name,
        "seed": seed,
        "control_period": scenario.control_period,
        "plant_mode": scenario.plant.mode,
        "fixtures": controller.fixture_names(),
        # Each fixture error's display unit ("mm" from m, "deg" from rad), for plots of the log.
        "fixture_units": [  # None: no error of its own (not plotted)
            f.error_unit[1] if f.has_error else None for f in controller.problem.fixtures
        ],
        "joints": joint_names(sim.model.plant),
        "phases": [p.name for p in sim.task.phases()],
        # Why it held: the first report of each status other than OK (reason, t, message).
        "first_reports": controller.first_reports(controller.GetMyContextFromRoot(context)),
    }
    return TrialLog(**{name: np.asarray(values[name]) for name in ARRAYS}, meta=meta)


def _progress_bar(total: float, name: str):
    from tqdm import tqdm

    return tqdm(
        total=total, unit="sim s", desc=name, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s"
    )
