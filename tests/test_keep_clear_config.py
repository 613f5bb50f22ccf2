"""Tests of a scenario's ``keep_clear:`` list: one fixture against any scenario's environment."""

import numpy as np
import pytest

from vf_drake.clearance.config import AddToPhases, BuildKeepClear, KeepClearConfig
from vf_drake.diagram import BuildSimulation, MakeControlModel
from vf_drake.errors import ScenarioError
from vf_drake.fixtures import FollowInput, KeepClear
from vf_drake.problem import Phase
from vf_drake.scenario import LoadScenarioText
from vf_drake.simulation import RunScenario

#: The tool pushed straight down at 10 mm/s, its tip 3 mm above a plate; the plate is the
#: scenario's environment, to be kept 2 mm from the tool.
PUSH = """
robot: {model: package://vf_drake/steady_hand/steady_hand.sdf}
tool: {model: package://vf_drake/tools/straight_tool.sdf, body: tool}
phantoms:
  plate: {model: package://vf_drake/phantoms/flat_plate.sdf, pose: {translation: [0, 0, 0.277]}}
task_frames: [{name: tool_tip, frame: tool_tip}]
task: !FixtureListTask
  fixtures: [{type: FollowInput, name: push, frame: tool_tip, components: translation}]
  velocity: [0.0, 0.0, -0.01]
surgeon: {tremor_amplitude: 0.0, drift_speed: 0.0, aim_error: 0.0, wobble: 0.0}
control_period: 0.001
plant: {mode: %s}
duration: 0.6
%s
"""

CLEAR = """
keep_clear:
  - {name: plate_clear, robot_bodies: [tool], forbidden: [plate], min_distance: 0.002}
"""


def tool_to_plate(sim, log) -> np.ndarray:
    """The tool's distance to the plate at each logged q (m), measured independently."""
    plant, diagram = sim.model.plant, sim.model.diagram
    probe = KeepClear(
        "probe", plant, ["tool"], ["flat_plate"], min_distance=0.0, influence_distance=0.1
    )
    root = diagram.CreateDefaultContext()
    context = plant.GetMyMutableContextFromRoot(root)
    out = []
    for q in log.q:
        plant.SetPositions(context, q)
        out.append(probe.ClosestPairs(context, limit=1)[0].distance)
    return np.array(out)


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_keep_clear_entry_stops_the_tool_at_d_min(mode):
    result = RunScenario(LoadScenarioText(PUSH % (mode, CLEAR)))
    log, sim = result.logs[0], result.simulations[0]
    assert "plate_clear" in log.meta["fixtures"]
    assert result.metrics["status_counts"] == {}
    distance = tool_to_plate(sim, log)
    assert distance[0] == pytest.approx(0.003, abs=1e-6)
    # The dynamic servo lags its command by a few µm; the kinematic robot does not.
    slack = 1e-7 if mode == "kinematic" else 2e-5
    assert distance.min() >= 0.002 - slack
    assert distance[-1] == pytest.approx(0.002, abs=slack)
    # Its metric is in mm as the task's own fixtures' are (found on the controller, not the task).
    assert result.metrics["errors"]["fixture.plate_clear"]["unit"] == "mm"
    assert result.metrics["errors"]["fixture.plate_clear"]["max"] <= slack * 1e3
    # For plots of the log: push is a FollowInput, with no error of its own to plot.
    assert log.meta["fixture_units"] == [None, "mm"]


def test_without_the_entry_the_tool_goes_through_the_plate():
    result = RunScenario(LoadScenarioText(PUSH % ("kinematic", "")))
    assert tool_to_plate(result.simulations[0], result.logs[0])[-1] < -0.002


def test_the_default_robot_is_the_tool_and_the_default_forbidden_set_the_environment():
    scenario = LoadScenarioText(PUSH % ("kinematic", "keep_clear: [{name: env}]"))
    model = MakeControlModel(scenario)
    fixture = BuildKeepClear(scenario.keep_clear[0], model.plant, model.scene, field_name="k")
    assert fixture.robot_bodies == ["tool"]
    assert set(fixture.forbidden_bodies) == {"base", "flat_plate"}
    assert fixture.min_distance == 0.002 and fixture.weight == 1e3


def test_entries_join_every_phase():
    scenario = LoadScenarioText(PUSH % ("kinematic", CLEAR))
    sim = BuildSimulation(scenario)
    problem = sim.controller.problem
    assert [f.name for f in problem.phases[0].fixtures] == ["push", "plate_clear"]
    push = problem.phases[0].fixtures[0]
    phases = [Phase("a", [push]), Phase("b", [FollowInput("other", push.frame)])]
    joined = AddToPhases(phases, [problem.phases[0].fixtures[1]])
    assert [[f.name for f in p.fixtures] for p in joined] == [
        ["push", "plate_clear"],
        ["other", "plate_clear"],
    ]
    assert joined[1].fixtures[1] is joined[0].fixtures[1]
    assert AddToPhases(phases, []) == phases
    with pytest.raises(
        ScenarioError, match=r"field 'keep_clear': 'push' is also the name of a fixture"
    ):
        AddToPhases(phases, [FollowInput("push", push.frame)])


@pytest.mark.parametrize(
    "entry, message",
    [
        (
            "{min_distance: 0.002}",
            r"field 'keep_clear\[0\].name': a keep_clear entry needs a name",
        ),
        (
            "{name: k, min_distance: 0.002, influence_distance: 0.001}",
            r"field 'keep_clear\[0\].influence_distance': must exceed min_distance \(0.002 m\)",
        ),
        (
            "{name: k, max_pairs: 0}",
            r"field 'keep_clear\[0\].max_pairs': must be an integer from 1",
        ),
        ("{name: k, recovery: soft}", r"field 'keep_clear\[0\].recovery': must be 'approach' or"),
        (
            "{name: k, narrowphase: gjk}",
            r"field 'keep_clear\[0\].narrowphase': must be 'exact' or",
        ),
        (
            "{name: k, min_distance: -1.0}",
            r"field 'keep_clear\[0\].min_distance': must be a finite",
        ),
        (
            "{name: k, approach_time: -0.01}",
            r"field 'keep_clear\[0\].approach_time': must be a finite number ≥ 0",
        ),
    ],
)
def test_entry_values_are_checked(entry, message):
    from vf_drake.scenario import CheckScenario

    scenario = LoadScenarioText(PUSH % ("kinematic", f"keep_clear: [{entry}]"))
    with pytest.raises(ScenarioError, match=message):
        CheckScenario(scenario)


def test_names_must_be_unique_and_bodies_must_exist():
    from vf_drake.scenario import CheckScenario

    twice = LoadScenarioText(PUSH % ("kinematic", "keep_clear: [{name: k}, {name: k}]"))
    with pytest.raises(ScenarioError, match=r"field 'keep_clear\[0\].name': 'k' is used twice"):
        CheckScenario(twice)
    missing = LoadScenarioText(PUSH % ("kinematic", "keep_clear: [{name: k, forbidden: [table]}]"))
    with pytest.raises(
        ScenarioError,
        match=r"field 'keep_clear\[0\]': fixture 'k': forbidden: no body 'table'",
    ):
        BuildSimulation(missing)
    config = KeepClearConfig(name="k")
    no_tool = LoadScenarioText(
        (PUSH % ("kinematic", "")).replace("frame: tool_tip}]", "frame: tool_flange}]")
        + "\ntool: {model: ''}\n"
    )
    model = MakeControlModel(no_tool)
    with pytest.raises(ScenarioError, match=r"'k.robot_bodies': the scenario has no tool"):
        BuildKeepClear(config, model.plant, model.scene, field_name="k")
