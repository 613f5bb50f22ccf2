"""A run whose logs would not fit in memory is refused before it starts (simulation.py)."""

import pytest

import vf_drake.simulation as simulation
from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.errors import ScenarioError
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario

#: A small machine: 64 MiB, of which the logs may take half.
SMALL = 64 * 2**20


@pytest.fixture
def small_machine(monkeypatch):
    monkeypatch.setattr(simulation, "PhysicalMemory", lambda: SMALL)


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_run_whose_logs_would_not_fit_is_refused_before_it_starts(small_machine, jobs):
    # 0.43 MiB per simulated second: 2 × 60 s with room for the running trials' growth.
    scenario = LoadScenario(DIAGRAMS_DIR / "virtual_rcm.yaml", duration=60.0)
    with pytest.raises(ScenarioError) as e:
        RunScenario(scenario, trials=2, jobs=jobs, progress=False)
    message = str(e.value)
    assert message.startswith("field 'duration': 2 trial(s) of 60 s at 1000 Hz would log ")
    assert "more than 50% of this machine's 0.0625 GiB of memory" in message
    assert "MiB per simulated second); run shorter or fewer trials" in message


def test_a_run_that_fits_runs(small_machine):
    scenario = LoadScenario(DIAGRAMS_DIR / "virtual_rcm.yaml", duration=0.2)
    run = RunScenario(scenario, trials=1, progress=False)
    assert len(run.logs) == 1 and len(run.logs[0].t) >= 200


def test_the_machines_memory_is_known_here():
    memory = simulation.PhysicalMemory()
    assert memory is not None and memory > 2**28  # this check runs on Linux, > 256 MiB
