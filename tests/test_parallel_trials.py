"""RunScenario's trials in parallel processes: the same logs as a serial run."""

import numpy as np
import pytest

from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.errors import ScenarioError
from vf_drake.logs import LoadLogs
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario

#: The status columns that are not wall-clock timings (code, residual, solver_called,
#: bound_active): tick_time_us and solve_time_us differ from run to run.
DETERMINISTIC_STATUS = [0, 1, 4, 5]


def _scenario():
    return LoadScenario(DIAGRAMS_DIR / "virtual_rcm.yaml", duration=0.3)


def test_parallel_trials_log_what_serial_trials_log(tmp_path):
    serial = RunScenario(_scenario(), trials=3, seed=7, progress=False)
    path = tmp_path / "parallel.npz"
    parallel = RunScenario(_scenario(), trials=3, seed=7, progress=False, jobs=2, log_path=path)
    assert len(parallel.logs) == 3 and len(parallel.wall_time) == 3
    for a, b in zip(serial.logs, parallel.logs):
        assert a.meta["seed"] == b.meta["seed"]
        for name in ("t", "q", "v", "q_cmd", "fixture_errors", "user_input"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        np.testing.assert_array_equal(
            a.status[:, DETERMINISTIC_STATUS], b.status[:, DETERMINISTIC_STATUS]
        )
    # Trials differ from each other (their seeds), and the metrics agree.
    assert not np.array_equal(parallel.logs[0].q, parallel.logs[1].q)
    assert serial.metrics["errors"] == parallel.metrics["errors"]
    # The log file holds every trial, in order.
    saved = LoadLogs(path)
    assert [log.meta["seed"] for log in saved] == [7, 8, 9]


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True])
def test_jobs_must_be_a_positive_integer(jobs):
    with pytest.raises(ValueError, match="jobs must be an integer"):
        RunScenario(_scenario(), trials=2, progress=False, jobs=jobs)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"trials": 0}, "argument trials: must be an integer from 1 to 1000; got 0"),
        ({"trials": 2.0}, "argument trials: must be an integer from 1 to 1000; got 2.0"),
        ({"seed": -1}, "argument seed: must be an integer from 0 to 4294967295; got -1"),
    ],
)
def test_trials_and_seed_overrides_are_checked_as_a_scenarios_are(overrides, message):
    with pytest.raises(ScenarioError) as e:
        RunScenario(_scenario(), progress=False, **overrides)
    assert str(e.value) == message


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"realtime_rate": -1.0}, "realtime_rate must be finite and ≥ 0"),
        ({"realtime_rate": float("nan")}, "realtime_rate must be finite and ≥ 0"),
        ({"record": "replay.html"}, "record needs a meshcat"),  # nothing would be recorded
    ],
)
def test_pacing_and_recording_arguments_are_checked(overrides, message):
    with pytest.raises(ValueError, match=message):
        RunScenario(_scenario(), progress=False, **overrides)
