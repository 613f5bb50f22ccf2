"""Nothing lost (issue 9): an interrupted run still leaves a readable log up to its last tick.

A run is interrupted by Ctrl-C (KeyboardInterrupt) or an exception in the middle of a trial —
raised by the controller's tick, or by a small LeafSystem in the diagram — through
:func:`RunScenario`, through ``vf-drake simulate`` in-process, and with a real SIGINT sent to a
real ``vf-drake`` process (exit status 130). Every time, ``--log`` loads with every tick
simulated before the interruption, in order, and says it was interrupted.
"""

import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pydrake.systems.framework import LeafSystem

import vf_drake.diagram as diagram_module
import vf_drake.simulation as simulation_module
from vf_drake.cli import DIAGRAMS_DIR, main
from vf_drake.errors import ScenarioError, SimulationError
from vf_drake.logs import ARRAYS, LoadLogs
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario

from far_mass_arm import WriteFarMassArm

H = 1e-3  # virtual_rcm's control period (s)


def _scenario(**overrides):
    return LoadScenario(DIAGRAMS_DIR / "virtual_rcm.yaml", **overrides)


def _interrupt_tick(monkeypatch, tick: int, error: BaseException, *, trial: int = 0):
    """Makes the controller's ``tick``-th tick (0-based) of trial ``trial`` raise ``error``.

    Returns the list of the number of ticks each trial completed.
    """
    build = simulation_module.BuildSimulation
    completed = []

    def build_simulation(*args, **kwargs):
        sim = build(*args, **kwargs)
        problem = sim.controller.problem
        solve = problem.Solve
        index = len(completed)
        completed.append(0)

        def interrupted_solve(*a, **kw):
            if index == trial and completed[index] == tick:
                raise error
            completed[index] += 1
            return solve(*a, **kw)

        problem.Solve = interrupted_solve
        return sim

    monkeypatch.setattr(simulation_module, "BuildSimulation", build_simulation)
    return completed


def _assert_log_up_to(trial_log, ticks: int, interrupted: str | None):
    """Every tick 0 … ticks − 1 is in the log (its status in the next row), in order."""
    assert trial_log.ticks == ticks + 1  # rows at 0, h, …, ticks·h
    np.testing.assert_allclose(trial_log.t, np.arange(ticks + 1) * H, atol=1e-12)
    for name in ARRAYS:
        assert len(getattr(trial_log, name)) == trial_log.ticks, name
    assert np.all(np.isfinite(trial_log.q))
    assert np.any(np.diff(trial_log.q, axis=0) != 0)  # the robot moved before it stopped
    assert trial_log.meta.get("interrupted") == interrupted


@pytest.mark.parametrize(
    "error", [KeyboardInterrupt(), RuntimeError("a bridge failed")], ids=["ctrl_c", "exception"]
)
def test_an_interrupted_run_leaves_every_tick_in_its_log(tmp_path, monkeypatch, error):
    log = tmp_path / "run.npz"
    completed = _interrupt_tick(monkeypatch, 137, error)
    with pytest.raises(type(error)) as info:
        RunScenario(_scenario(duration=1.0), log_path=str(log), progress=False)
    assert completed == [137]
    if isinstance(error, RuntimeError):  # in one line, without the diverging plant's hint
        assert isinstance(info.value, SimulationError)
        assert str(info.value) == "trial 0 (seed 0) stopped at t = 0.137 s: a bridge failed"
    (trial,) = LoadLogs(log)
    _assert_log_up_to(trial, 137, type(error).__name__)
    assert trial.meta["scenario"] == "virtual_rcm" and trial.meta["fixtures"] == ["pivot", "cone"]
    assert not list(tmp_path.glob("*.tmp"))  # written atomically, nothing half-written left


def test_an_interrupted_second_trial_keeps_the_first_whole(tmp_path, monkeypatch):
    log = tmp_path / "run.npz"
    _interrupt_tick(monkeypatch, 60, KeyboardInterrupt(), trial=1)
    with pytest.raises(KeyboardInterrupt):
        RunScenario(_scenario(duration=0.1), trials=3, log_path=str(log), progress=False)
    first, second = LoadLogs(log)
    assert first.ticks == 101 and "interrupted" not in first.meta
    _assert_log_up_to(second, 60, "KeyboardInterrupt")
    assert [first.meta["seed"], second.meta["seed"]] == [0, 1]


class Saboteur(LeafSystem):
    """Raises ``error`` from a periodic publish at ``time`` (s): a system that fails."""

    def __init__(self, time: float, error: BaseException):
        super().__init__()
        self._time, self._error = time, error
        self.DeclarePeriodicPublishEvent(H, 0.0, self._Check)

    def _Check(self, context):
        if context.get_time() >= self._time - 1e-9:
            raise self._error


def test_a_failing_system_in_the_diagram_leaves_the_log_up_to_it(tmp_path, monkeypatch):
    add_input = diagram_module.AddInputSource

    def add_input_source(builder, *args, **kwargs):
        builder.AddNamedSystem("saboteur", Saboteur(0.25, ValueError("a sensor driver died")))
        return add_input(builder, *args, **kwargs)

    monkeypatch.setattr(diagram_module, "AddInputSource", add_input_source)
    log = tmp_path / "run.npz"
    with pytest.raises(ValueError, match="a sensor driver died"):
        RunScenario(_scenario(duration=1.0), log_path=str(log), progress=False)
    (trial,) = LoadLogs(log)
    # The saboteur raised at 0.25 s: the rows up to then (ticks 0 … 249) are all there.
    assert trial.meta["interrupted"] == "ValueError"
    assert trial.t[-1] == pytest.approx(0.25, abs=1.5 * H)
    np.testing.assert_allclose(trial.t, np.arange(trial.ticks) * H, atol=1e-12)


def test_the_cli_writes_the_log_and_exits_130_on_ctrl_c(tmp_path, monkeypatch, capsys):
    log = tmp_path / "run.npz"
    _interrupt_tick(monkeypatch, 80, KeyboardInterrupt())
    code = main(["simulate", "virtual_rcm", "--duration", "1.0", "--log", str(log), "--quiet"])
    assert code == 130
    assert capsys.readouterr().err.strip() == "vf-drake: interrupted"
    (trial,) = LoadLogs(log)
    _assert_log_up_to(trial, 80, "KeyboardInterrupt")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_real_sigint_or_sigterm_leaves_a_readable_log(tmp_path, signum):
    """vf-drake paced at real time (--meshcat) gets SIGINT (Ctrl-C) or SIGTERM (kill,
    timeout: it had exited at once, without the log) a second into the simulation."""
    log = tmp_path / "run.npz"
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "vf_drake.cli",
            "simulate",
            "virtual_rcm",
            "--meshcat",
            "--meshcat-wait",  # no browser comes: run at once
            "0",
            "--duration",
            "60",
            "--log",
            str(log),
            "--quiet",
        ],
        stderr=subprocess.PIPE,
        text=True,
        # A pytest-xdist worker ignores SIGINT, and a child would inherit that: Python then
        # installs no KeyboardInterrupt handler. A user's shell starts vf-drake with the default.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        # "Meshcat: <url>" is printed just before the run starts (after Drake's own INFO line).
        lines = []
        while not (lines and lines[-1].startswith("Meshcat: ")) and len(lines) < 5:
            lines.append(process.stderr.readline())
        assert lines[-1].startswith("Meshcat: http://localhost:"), lines
        time.sleep(1.5)
        process.send_signal(signum)
        rest = process.communicate(timeout=60)[1]
    finally:
        process.kill()
        process.wait()
    assert process.returncode == 130, rest
    assert "Traceback" not in rest
    assert rest.strip().splitlines()[-1] == "vf-drake: interrupted"
    (trial,) = LoadLogs(log)
    assert trial.meta["interrupted"] == "KeyboardInterrupt"
    assert 100 < trial.ticks < 60_000
    np.testing.assert_allclose(trial.t, np.arange(trial.ticks) * H, atol=1e-9)
    assert np.all(np.isfinite(trial.q))


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_diverging_plant_stops_the_run_with_one_line_and_keeps_its_ticks(tmp_path, jobs):
    """A robot model with link_4's centre of mass 1000 km away: the dynamic plant's solver
    (SAP) fails to converge within a few steps, and Drake raises. The run stops with one line
    saying when and why, the log keeps the ticks simulated, and the CLI exits 2."""
    scenario = LoadScenario(DIAGRAMS_DIR / "trocar.yaml", duration=0.1)
    scenario.robot.model = str(WriteFarMassArm(tmp_path))
    log = tmp_path / "run.npz"
    with pytest.raises(SimulationError) as info:
        RunScenario(scenario, trials=jobs, jobs=jobs, log_path=str(log), progress=False)
    message = str(info.value)
    assert "\n" not in message, message
    assert re.match(r"trial (\d) \(seed \1\) stopped at t = ", message), message  # either one
    assert "The SAP solver failed to converge" in message and "masses, inertias" in message
    for trial in LoadLogs(log):
        assert trial.meta["interrupted"] == "RuntimeError" and 1 <= trial.ticks < 100
    # A library caller without a log file has them too.
    assert [t.ticks for t in info.value.logs] == [t.ticks for t in LoadLogs(log)]
    assert (
        main(
            [
                "simulate",
                "trocar",
                "--set",
                f"robot.model={scenario.robot.model}",
                "--duration",
                "0.1",
            ]
        )
        == 2
    )


def test_an_unwritable_log_path_is_refused_before_the_run(monkeypatch):
    """Through the library as through the CLI: a run whose log cannot be written would lose
    it after simulating every trial."""
    completed = _interrupt_tick(monkeypatch, 10**9, RuntimeError("never"))
    with pytest.raises(ScenarioError, match=r"log_path: cannot write /proc/run\.npz"):
        RunScenario(_scenario(duration=0.05), log_path="/proc/run.npz", progress=False)
    assert completed == [], "refused before the first trial was built"
