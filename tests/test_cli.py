"""The vf-drake command line: simulate (metrics, log, plot, record), list, and clear errors."""

import io
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from vf_drake import cli
from vf_drake.cli import DIAGRAMS_DIR, main
from vf_drake.logs import LoadLogs


def test_simulate_writes_metrics_log_and_plot(tmp_path, capsys):
    metrics, log, plot = tmp_path / "m.json", tmp_path / "l.npz", tmp_path / "p.png"
    code = main(
        [
            "simulate",
            "virtual_rcm",
            "--duration",
            "0.2",
            "--trials",
            "2",
            "--metrics",
            str(metrics),
            "--log",
            str(log),
            "--plot",
            str(plot),
        ]
    )
    assert code == 0
    m = json.loads(metrics.read_text())
    assert set(m) >= {"scenario", "trials", "ticks", "tick_time_us", "status_counts", "errors"}
    assert m["trials"] == 2 and m["ticks"] == 2 * 201
    assert set(m["tick_time_us"]) == {"median", "p99"}
    assert 0.0 <= m["solver_call_share"] <= m["bound_active_share"] <= 1.0
    pivot = m["errors"]["pivot_error"]
    assert set(pivot) == {"mean", "std", "max", "unit"} and pivot["unit"] == "mm"
    assert pivot["max"] >= pivot["mean"] >= 0
    logs = LoadLogs(log)
    assert len(logs) == 2 and logs[0].ticks == 201
    assert plot.stat().st_size > 10_000
    table = capsys.readouterr().out
    assert "pivot_error" in table and "tick time" in table and "solver called" in table


def test_simulate_options_override_the_scenario(tmp_path):
    metrics = tmp_path / "m.json"
    code = main(
        [
            "simulate",
            str(DIAGRAMS_DIR / "virtual_rcm.yaml"),
            "--duration",
            "0.1",
            "--control-period",
            "0.01",
            "--plant",
            "dynamic",
            "--seed",
            "3",
            "--quiet",
            "--metrics",
            str(metrics),
        ]
    )
    assert code == 0
    assert json.loads(metrics.read_text())["ticks"] == 11


def test_simulate_help_says_the_run_options_default_to_the_scenarios(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())  # as argparse wraps it
    for expected in (
        "simulated seconds per trial (default: the scenario's duration)",
        "number of trials, seeds seed, seed+1, ... (default: the scenario's trials)",
        "random seed of the first trial (default: the scenario's seed)",
        "control period (s) (default: the scenario's control_period)",
    ):
        assert expected in help_text


def test_list_prints_one_line_per_scenario(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    names = sorted(p.stem for p in DIAGRAMS_DIR.glob("*.yaml"))
    assert [line.split()[0] for line in lines] == names


def test_bad_scenario_prints_one_line_and_exits_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("control_period: -1\n")
    run = subprocess.run(
        [sys.executable, "-m", "vf_drake.cli", "simulate", str(bad)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert run.stderr.strip().splitlines() == [
        f"vf-drake: error: {bad}: field 'control_period': must be a finite number > 0; got -1.0"
    ]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--trials", "0"], "field 'trials': must be an integer from 1 to 1000; got 0"),
        (["--seed", "-3"], "field 'seed': must be an integer from 0 to 4294967295; got -3"),
        # Drake's RandomGenerator would wrap the second trial's seed to 0: the first's stream.
        (
            ["--seed", "4294967295", "--trials", "2"],
            "field 'seed': must be an integer from 0 to 4294967294; got 4294967295",
        ),
    ],
)
def test_bad_trials_or_seed_are_a_clear_error(capsys, argv, message):
    assert main(["simulate", "virtual_rcm", "--duration", "0.01", *argv]) == 2
    assert capsys.readouterr().err.strip().endswith(message)


def test_unwritable_outputs_are_refused_before_the_run(tmp_path, capsys):
    argv = ["simulate", "virtual_rcm", "--duration", "0.01", "--quiet"]
    assert main([*argv, "--plot", str(tmp_path / "fig.bogus")]) == 2
    assert "argument --plot: the file's extension must be 'avif'," in capsys.readouterr().err
    assert main([*argv, "--metrics", str(tmp_path)]) == 2  # a folder
    assert f"argument --metrics: cannot write {tmp_path}" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main([*argv, "--log", str(blocker / "log.npz")]) == 2  # a file in the way
    assert "argument --log: cannot make" in capsys.readouterr().err
    assert main(["bench", "--quick", "--json", str(tmp_path)]) == 2  # refused before measuring
    assert f"argument --json: cannot write {tmp_path}" in capsys.readouterr().err
    # A folder that takes no new file, whatever its permission bits say (and to root too).
    assert main(["bench", "--quick", "--json", "/proc/bench.json"]) == 2
    assert "argument --json: cannot write /proc/bench.json" in capsys.readouterr().err
    # A new folder is made; the figure's extension may be in capitals.
    figure = tmp_path / "new" / "folder" / "fig.PNG"
    assert main([*argv, "--plot", str(figure)]) == 0
    assert figure.stat().st_size > 0


@pytest.mark.parametrize(
    "argv, message",
    [
        # Only the robot's connection takes it: it would be silently unused.
        (
            ["simulate", "virtual_rcm", "--lcm-url", "udpm://239.255.76.67:7667"],
            "argument --lcm-url: the robot's LCM URL, for a run with --plant lcm; this run's "
            "plant is 'dynamic'",
        ),
        # memq:// reaches its own process only: the robot would never be heard from.
        (
            ["simulate", "virtual_rcm", "--plant", "lcm", "--lcm-url", "memq://"],
            "--lcm-url: 'memq://' is LCM's in-process queue, which no other process reaches",
        ),
        (
            ["simulate", "virtual_rcm", "--plant", "lcm", "--set", "plant.lcm_url=memq://"],
            "field 'plant.lcm_url': 'memq://' is LCM's in-process queue",
        ),
        (
            ["robot-driver", "virtual_rcm", "--lcm-url", "memq://"],
            "--lcm-url: 'memq://' is LCM's in-process queue",
        ),
        # LCM warns of an option it does not read on stderr, and opens the bus without it.
        (
            ["robot-driver", "virtual_rcm", "--lcm-url", "udpm://239.255.76.67:7667?tll=0"],
            "--lcm-url: its option 'tll' must be 'ttl' or 'recv_buf_size'",
        ),
    ],
)
def test_an_lcm_url_that_cannot_reach_the_robot_is_refused(capsys, argv, message):
    assert main([*argv, "--duration", "0.01"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and message in err, err


def test_missing_scenario_is_a_clear_error(capsys):
    assert main(["simulate", "no_such_scenario"]) == 2
    err = capsys.readouterr().err
    assert "no_such_scenario: no such scenario file, nor a shipped scenario" in err
    assert "`vf-drake list` shows them" in err
    # A typo names the shipped scenarios it is close to, for every command that takes one.
    assert main(["simulate", "virtual-rcm"]) == 2
    assert "did you mean 'virtual_rcm'" in capsys.readouterr().err
    assert main(["robot-driver", "sutring"]) == 2
    assert "did you mean 'suturing'" in capsys.readouterr().err


def test_log_of_a_run_has_every_tick_in_order(tmp_path):
    log = tmp_path / "l.npz"
    assert (
        main(["simulate", "virtual_rcm", "--duration", "0.05", "--log", str(log), "--quiet"]) == 0
    )
    (trial,) = LoadLogs(log)
    assert np.all(np.diff(trial.t) > 0)
    assert trial.meta["fixtures"] == ["pivot", "cone"]


def test_jobs_runs_trials_in_processes_and_refuses_nonsense(tmp_path, capsys):
    metrics = tmp_path / "m.json"
    argv = ["simulate", "virtual_rcm", "--duration", "0.2", "--trials", "2", "--quiet"]
    assert main([*argv, "--jobs", "2", "--metrics", str(metrics)]) == 0
    assert json.loads(metrics.read_text())["trials"] == 2
    for bad in ("0", "two"):
        run = subprocess.run(
            [sys.executable, "-m", "vf_drake.cli", *argv, "--jobs", bad],
            capture_output=True,
            text=True,
            check=False,
        )
        assert run.returncode == 2 and "--jobs: must be an integer ≥ 1" in run.stderr


class FakeMeshcat:
    """``GetNumActiveConnections`` from a list (its last value repeated), as browsers come."""

    def __init__(self, connections):
        self.connections = list(connections)
        self.asked = 0

    def GetNumActiveConnections(self):
        self.asked += 1
        return self.connections[min(self.asked, len(self.connections)) - 1]

    def web_url(self):
        return "http://localhost:7000"


class Terminal(io.StringIO):
    """A stdin that is a terminal, holding what the user types."""

    def isatty(self):
        return True


class CtrlC(Terminal):
    """A terminal whose user presses Ctrl-C."""

    def readline(self, *args):
        raise KeyboardInterrupt


def test_meshcat_waits_for_a_browser_before_the_run(monkeypatch, capsys):
    monkeypatch.setattr(cli, "MESHCAT_POLL", 0.0)
    meshcat = FakeMeshcat([0, 0, 0, 1])
    assert cli.WaitForBrowser(meshcat, 60.0) is True
    assert meshcat.asked == 4  # asked until one connected, then run
    assert capsys.readouterr().err == (
        "Meshcat: open http://localhost:7000 in a browser; the run starts when it connects "
        "(at most 60 s from now)\n"
    )


def test_meshcat_runs_anyway_when_no_browser_connects_in_time(monkeypatch, capsys):
    monkeypatch.setattr(cli, "MESHCAT_POLL", 0.01)
    start = time.monotonic()
    assert cli.WaitForBrowser(FakeMeshcat([0]), 0.05) is False
    assert 0.05 <= time.monotonic() - start < 1.0
    assert capsys.readouterr().err.endswith("Meshcat: no browser connected in 0.05 s; running\n")
    assert cli.WaitForBrowser(FakeMeshcat([0]), 0.0) is False  # no wait, nothing said
    assert cli.WaitForBrowser(FakeMeshcat([2]), 60.0) is True  # already there: no wait
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("terminal", [Terminal, CtrlC])
def test_meshcat_stays_up_after_the_run_until_enter_at_a_terminal(monkeypatch, capsys, terminal):
    stdin = terminal("\nmore\n")
    monkeypatch.setattr(sys, "stdin", stdin)
    cli.KeepMeshcatUp(FakeMeshcat([1]))  # Ctrl-C ends the wait as Enter does
    assert capsys.readouterr().err == (
        "Meshcat: the run is over; http://localhost:7000 stays up until you press Enter\n"
    )
    assert stdin.read() == ("more\n" if terminal is Terminal else "\nmore\n")  # the Enter read
    batch = io.StringIO("\n")
    monkeypatch.setattr(sys, "stdin", batch)
    cli.KeepMeshcatUp(FakeMeshcat([1]))  # not a terminal: no wait
    assert capsys.readouterr().err == "" and batch.read() == "\n"


def test_simulate_with_meshcat_prints_its_url_and_does_not_wait_in_a_batch(monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))
    argv = ["simulate", "virtual_rcm", "--duration", "0.02", "--quiet", "--meshcat"]
    assert main([*argv, "--meshcat-wait", "0"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("Meshcat: http://localhost:") and "press Enter" not in err
    assert main(argv[:-1] + ["--meshcat-wait", "1"]) == 2
    assert capsys.readouterr().err.strip() == (
        "vf-drake: error: argument --meshcat-wait: the wait for a browser, for a run with "
        "--meshcat"
    )
