"""MakeDiagram and RunScenario: every shipped scenario builds and runs in both plant modes."""

import json

import numpy as np
import pytest
from pydrake.geometry import Role

from vf_drake.cli import DIAGRAMS_DIR, main
from vf_drake.controller import STATUS_FIELDS
from vf_drake.diagram import BuildSimulation, MakeDiagram
from vf_drake.logs import LoadLogs
from vf_drake.metrics import FormatMetrics
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario

from users_arm import ThreeJointUrdf

SCENARIOS = sorted(p.stem for p in DIAGRAMS_DIR.glob("*.yaml"))


def _scenario(name, **overrides):
    return LoadScenario(DIAGRAMS_DIR / f"{name}.yaml", **overrides)


def test_diagram_has_named_systems_and_no_meshcat_by_default():
    diagram = MakeDiagram(_scenario("virtual_rcm"))
    names = {s.get_name() for s in diagram.GetSystems()}
    assert {"controller", "surgeon", "plant", "servo_feedforward", "log", "log.signals"} <= names
    assert not any("meshcat" in n.lower() for n in names)


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_runs_from_the_cli_in_both_plant_modes(tmp_path, name, mode):
    h = _scenario(name).control_period
    duration = max(0.05, 3 * h)  # at least a few ticks, whatever the period
    metrics, log_path = tmp_path / "m.json", tmp_path / "log.npz"
    argv = ["simulate", name, "--plant", mode, "--duration", str(duration), "--trials", "1"]
    assert main([*argv, "--metrics", str(metrics), "--log", str(log_path), "--quiet"]) == 0
    (log,) = LoadLogs(log_path)
    assert log.ticks == pytest.approx(round(duration / h) + 1, abs=1)
    assert log.meta["plant_mode"] == mode
    assert np.all(np.isfinite(log.q))
    m = json.loads(metrics.read_text())
    assert m["scenario"] == name and m["trials"] == 1 and m["ticks"] == log.ticks
    assert m["tick_time_us"]["median"] > 0
    assert m["errors"], "a run reports errors"


def test_kinematic_robot_follows_the_command_exactly():
    scenario = _scenario("virtual_rcm", duration=0.05)
    scenario.plant.mode = "kinematic"
    result = RunScenario(scenario, progress=False)
    log = result.logs[0]
    # Logged before each tick: the robot is exactly where the last tick sent it.
    np.testing.assert_allclose(log.q, log.q_cmd, atol=1e-15)
    assert np.max(np.abs(np.diff(log.q, axis=0))) > 0


def test_dynamic_robot_tracks_the_command_closely():
    scenario = _scenario("virtual_rcm", duration=0.3)
    scenario.plant.mode = "dynamic"
    log = RunScenario(scenario, progress=False).logs[0]
    lag = np.max(np.abs(log.q - log.q_cmd), axis=0)
    assert np.all(lag < 2e-3), lag
    assert np.any(lag > 0), "a dynamic plant is not the command itself"


def test_trials_use_consecutive_seeds_and_differ():
    result = RunScenario(_scenario("virtual_rcm", duration=0.1), trials=2, seed=7, progress=False)
    assert [log.meta["seed"] for log in result.logs] == [7, 8]
    assert not np.allclose(result.logs[0].twist, result.logs[1].twist)
    assert result.metrics["trials"] == 2


LINE_SCENARIO = """
description: push along a line
task_frames: [{name: tip, frame: tool_tip}]
task: !FixtureListTask
  fixtures: [{type: MoveAlongLine, name: line, frame: tip, direction: [1, 0, 0]}]
  velocity: [0.01, 0.0, 0.0]
"""


def test_fixture_geometry_is_drawn_in_meshcat(tmp_path):
    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    record = tmp_path / "replay.html"
    RunScenario(_scenario("virtual_rcm", duration=0.1), meshcat=meshcat, record=str(record))
    assert meshcat.HasPath("/fixtures/pivot")
    assert meshcat.HasPath("/fixtures/cone")
    html = record.read_text()
    assert html.startswith("<!DOCTYPE html>") and "meshcat" in html.lower()
    assert len(html) > 10_000


def test_the_tool_trace_is_drawn(tmp_path):
    from pydrake.geometry import Meshcat

    path = tmp_path / "line.yaml"
    path.write_text(LINE_SCENARIO)
    meshcat = Meshcat()
    RunScenario(LoadScenario(path, duration=0.2), meshcat=meshcat, progress=False)
    assert meshcat.HasPath("/fixtures/trace")


def test_simulation_handles_expose_the_parts():
    scenario = _scenario("virtual_rcm")
    scenario.plant.mode = "kinematic"
    sim = BuildSimulation(scenario)
    assert sim.controller.fixture_names() == ["pivot", "cone"]
    assert sim.sim_plant is None and sim.visualizer is None
    assert set(sim.log_layout) >= {"state", "status", "fixture_errors", "user_input", "tremor"}
    assert sim.log_layout["status"].stop - sim.log_layout["status"].start == len(STATUS_FIELDS)


def test_the_active_phase_is_named_in_meshcat():
    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    RunScenario(_scenario("suturing", duration=0.05), meshcat=meshcat, progress=False)
    # Beside the force sensor's relax button (vf_drake/inputs/relax_button.py).
    assert meshcat.GetButtonNames() == ["Relax constraints", "phase 1/5: align_tip"]


@pytest.mark.parametrize("self_contact", [False, True])
def test_the_simulated_plant_takes_no_contact_with_the_phantoms(self_contact):
    """Contact with the phantoms is not simulated: their pieces keep their illustration but not
    their proximity role in the simulated plant; the robot and the tool keep theirs only with
    ``plant.self_contact``. The controller's model keeps all its collision geometry for the
    clearance queries."""
    scenario = _scenario("sinus_path")
    scenario.plant.self_contact = self_contact
    sim = BuildSimulation(scenario)

    def count(plant, scene_graph, body, role):
        """How many geometries of ``body`` have ``role`` in ``scene_graph``."""
        frame = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(body).index())
        return len(scene_graph.model_inspector().GetGeometries(frame, role))

    simulated = (sim.sim_plant, sim.diagram.GetSubsystemByName("scene_graph"))
    assert count(*simulated, "sinus_passage", Role.kIllustration) > 0
    assert count(*simulated, "sinus_passage", Role.kProximity) == 0
    for body in ("tool", "stage_x_link"):
        assert count(*simulated, body, Role.kIllustration) > 0
        assert (count(*simulated, body, Role.kProximity) > 0) == self_contact
    model = (sim.model.plant, sim.model.scene_graph)
    assert count(*model, "sinus_passage", Role.kProximity) > 0
    assert count(*model, "tool", Role.kProximity) > 0


#: The scripted hand pushes the tip down at 20 mm/s onto a plane 3 mm below it (the tip starts
#: at z = 0.29 m), then holds it there.
PLANE_SCENARIO = """
description: push down onto a plane
task_frames: [{name: tip, frame: tool_tip}]
task: !FixtureListTask
  fixtures:
    - {type: StayAbovePlane, name: floor, frame: tip, point: [0, 0, 0.287], normal: [0, 0, 1]}
  velocity: [0.0, 0.0, -0.02]
input: {source: script}
duration: 0.4
"""


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_a_planes_metric_is_the_depth_below_it_not_the_height_above(tmp_path, mode):
    path = tmp_path / "plane.yaml"
    path.write_text(PLANE_SCENARIO)
    scenario = LoadScenario(path)
    scenario.plant.mode = mode
    result = RunScenario(scenario, progress=False)
    log = result.logs[0]
    (column,) = np.flatnonzero(np.array(log.meta["fixtures"]) == "floor")
    height = log.fixture_errors[log.status[:, 2] > 0, column]  # the ticks' rows
    assert height[0] == pytest.approx(3e-3, abs=1e-5)  # starts 3 mm above the plane
    assert abs(height[-1]) < 1e-5  # pushed down onto it
    # The metric is the depth below the plane: |height| would report 3 mm, the start's.
    depth = max(0.0, -float(np.min(height)))
    assert result.metrics["errors"]["fixture.floor"]["max"] == pytest.approx(depth * 1e3)
    # The command stops on the plane; a dynamic robot's servo overshoots it by ~0.03 mm.
    assert depth < (1e-9 if mode == "kinematic" else 5e-5)
    # The summary says so: the plane was held, or left by the servo's lag on some ticks.
    beyond = result.metrics["beyond_tolerance"]
    printed = FormatMetrics(result.metrics)
    if mode == "kinematic":
        assert beyond == {} and "beyond tolerance: none" in printed
    else:
        floor, rows = beyond["floor"], len(log.t)  # every logged row, the first one's too
        assert 0 < floor["ticks"] < floor["of"] == rows
        assert floor["max"] == pytest.approx(depth * 1e3) and floor["unit"] == "mm"
        assert f"beyond tolerance: floor on {floor['ticks']} of {rows} ticks" in printed


def test_a_damped_approach_keeps_a_dynamic_robot_above_the_plane(tmp_path):
    """The same push on the dynamic plant with ``approach_time: 0.01``: the command closes at
    most a tenth of the gap a tick, so the servo's lag no longer carries the tip past."""
    path = tmp_path / "plane.yaml"
    path.write_text(
        PLANE_SCENARIO.replace("normal: [0, 0, 1]}", "normal: [0, 0, 1], approach_time: 0.01}")
    )
    scenario = LoadScenario(path)
    scenario.plant.mode = "dynamic"
    result = RunScenario(scenario, progress=False)
    log = result.logs[0]
    height = log.fixture_errors[log.status[:, 2] > 0, 0]
    assert abs(height[-1]) < 1e-5  # still pushed down onto the plane in 0.4 s
    assert result.metrics["errors"]["fixture.floor"]["max"] < 1e-4  # mm: against 0.028
    assert result.metrics["beyond_tolerance"] == {}  # within the solver's 1 µm slack


@pytest.mark.parametrize(
    "transmissions",
    [("j3", "j2", "j1"), ("j3", "j1"), ()],
    ids=["actuators in reverse order", "a joint without actuator", "no actuators"],
)
def test_a_users_urdf_runs_on_the_dynamic_plant_whatever_its_actuators(tmp_path, transmissions):
    """The servo's set-point reaches each joint whatever the URDF's ``<transmission>`` order
    (the plant takes it in the actuators' order), and a joint without one gets one. Before, the
    reversed order drove j1 toward j3's set-point (held as a state jump on the first tick), and
    a missing actuator failed to build."""
    (tmp_path / "users_arm.urdf").write_text(ThreeJointUrdf(transmissions))
    path = tmp_path / "users_arm.yaml"
    path.write_text(
        """
        robot:
          model: users_arm.urdf
          base_frame: base
          flange_frame: flange
          initial_positions: {j1: 0.2, j2: -0.1, j3: 0.3}
        tool: {model: ""}
        task_frames: [{name: tip, frame: flange}]
        task: !FixtureListTask
          fixtures:
            - {type: StayAbovePlane, name: floor, frame: tip, point: [0, 0, -1], normal: [0, 0, 1]}
          velocity: [0.01, 0.01, 0.0]
        input: {source: script}
        plant: {mode: dynamic, gravity_compensation: true}
        duration: 0.3
        """
    )
    log = RunScenario(LoadScenario(path), progress=False).logs[0]
    assert np.all(log.status[:, 0] == 0), "no tick held"
    moved = np.ptp(log.q, axis=0)
    assert np.all(moved[[0, 2]] > 1e-3), moved  # the push turns both revolute joints
    lag = np.max(np.abs(log.q - log.q_cmd), axis=0)
    assert np.all(lag < 2e-3), lag
