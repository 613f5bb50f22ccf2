"""The README's examples run as written (with a small arm of ours for the user's model)."""

import re
from pathlib import Path

import numpy as np

from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario

from users_arm import ThreeJointUrdf

README = Path(__file__).resolve().parents[1] / "README.md"


def _yaml_block(starting: str) -> str:
    """The README's ```yaml block whose first line starts with ``starting``."""
    blocks = re.findall(r"```yaml\n(.*?)```", README.read_text(), flags=re.S)
    (block,) = [b for b in blocks if b.startswith(starting)]
    return block


def test_the_fixture_list_example_runs_on_a_users_urdf(tmp_path):
    block = _yaml_block("robot:\n  model: my_arm.urdf")
    (tmp_path / "my_arm.urdf").write_text(ThreeJointUrdf(base="base_link", flange="tool0"))
    path = tmp_path / "example.yaml"
    path.write_text(block + "duration: 0.5\n")  # as written, with a short run
    result = RunScenario(LoadScenario(path), progress=False)
    log = result.logs[0]
    assert np.all(log.status[:, 0] == 0), "no tick held"
    assert result.metrics["beyond_tolerance"] == {}
    # The surgeon pushes the tip down into the floor through its start: it stays on it.
    assert result.metrics["errors"]["fixture.floor"]["max"] < 1e-3  # mm
    assert np.ptp(log.q[:, 0]) > 0.0  # and it moved along it
