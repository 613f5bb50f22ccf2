"""The virtual RCM task (§22.4.2) on the Steady Hand and on the serial arm."""

import dataclasses
import math
import re

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load

from vf_drake.errors import ScenarioError
from vf_drake.geometry import angle_between
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import Kinematics, RunScenario
from vf_drake.tasks.virtual_rcm import start_positions_on_cone, sweep_revolutions

from scenario_tasks import brief_trial, build_task, held_still

STEADY_HAND = "diagrams/virtual_rcm.yaml"
SERIAL_ARM = "diagrams/virtual_rcm_serial_arm.yaml"
PAPER_D_A = np.array([0.0, -0.2, 1.0]) / math.hypot(0.2, 1.0)


def short_run(path, *, mode="dynamic", duration=2.2, sweep_period=2.0, **overrides):
    """One trial of ``duration`` s with a faster sweep, so that it makes a full revolution."""
    scenario = LoadScenario(path, duration=duration, **overrides)
    scenario.plant.mode = mode
    scenario.task.sweep_period = sweep_period
    return RunScenario(scenario, trials=1, progress=False)


@pytest.mark.parametrize("path", [STEADY_HAND, SERIAL_ARM])
def test_the_scenarios_are_the_papers_setup_and_start_on_the_cone(path):
    scenario = LoadScenario(path)
    task, _ = build_task(scenario)
    # d_a = [0, −0.2, 1] for a shaft axis pointing away from the tip, γ = 15°, 0.1 mm, 0.2°.
    np.testing.assert_allclose(task.direction_W, -PAPER_D_A, atol=1e-15)
    assert task.angle == pytest.approx(math.radians(15.0))
    assert task.config.tolerance == 1e-4
    assert task.config.tolerance_deg == 0.2
    names = [f.name for p in task.phases() for f in p.fixtures]
    assert names == ["pivot", "cone"]
    k0 = task.context.kinematics(task.tip)
    assert np.linalg.norm(k0.p_WF - task.pivot_W) < 1e-6
    assert abs(angle_between(k0.axis_W, task.direction_W) - task.angle) < 1e-6
    assert k0.axis_W[2] < -0.8  # the tool points down


def test_the_steady_hand_pivot_is_10_mm_below_its_mechanical_rcm():
    scenario = LoadScenario(STEADY_HAND)
    task, model = build_task(scenario)
    plant = model.plant
    context = plant.CreateDefaultContext()  # q = 0: the robot's home
    p_rcm = plant.GetFrameByName("rcm").CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(task.pivot_W, p_rcm + [0.0, 0.0, -0.010], atol=1e-12)


def test_a_start_off_the_cone_is_refused_with_the_nearest_start_on_it():
    scenario = LoadScenario(STEADY_HAND)
    scenario.robot.initial_positions = {}  # q = 0: vertical, 3.69° off the cone
    with pytest.raises(ScenarioError) as raised:
        build_task(scenario)
    message = str(raised.value)
    prefix = (
        "field 'robot.initial_positions': the tool does not start on the virtual RCM "
        "(tip 0.000 mm from P_t, axis 3.690° off the 15° cone); set it to {"
    )
    assert message.startswith(prefix)
    assert message.endswith(
        "} (the nearest configuration on the cone), or set task.start: as_given"
    )
    # The suggestion, pasted into the scenario, starts on the cone.
    suggested = yaml_load(data=re.search(r"set it to (\{.*?\})", message).group(1))
    scenario.robot.initial_positions = {k: float(v) for k, v in suggested.items()}
    task, _ = build_task(scenario)
    assert task.config.start == "on_cone"


def test_an_unreachable_pivot_is_named_and_as_given_accepts_any_start():
    scenario = LoadScenario(STEADY_HAND)
    scenario.task.pivot = [0.0, 0.0, 2.0]  # 1.7 m above the robot
    with pytest.raises(
        ScenarioError,
        match=re.escape(
            "no configuration within the joint limits puts the tip there, or set task.start: "
            "as_given"
        ),
    ):
        build_task(scenario)
    scenario = LoadScenario(STEADY_HAND)
    scenario.robot.initial_positions = {}
    scenario.task.start = "as_given"
    task, _ = build_task(scenario)
    assert task.config.start == "as_given"


def test_start_positions_on_cone_solves_the_serial_arm_from_a_bent_seed():
    scenario = LoadScenario(SERIAL_ARM)
    task, model = build_task(scenario)
    seed = np.array([0.0, 0.7, 0.0, -1.4, 0.0, 1.0, 0.0])
    point = task.pivot_W + [0.02, -0.01, 0.0]
    q = start_positions_on_cone(model.plant, seed, task.tip, point, task.direction_W, 0.3)
    k = task.context.kinematics(task.tip, q)
    assert np.linalg.norm(k.p_WF - point) < 1e-6
    assert angle_between(k.axis_W, task.direction_W) == pytest.approx(0.3, abs=1e-6)
    assert np.all(q >= model.plant.GetPositionLowerLimits())
    assert np.all(q <= model.plant.GetPositionUpperLimits())


def test_the_surgeon_sweeps_around_the_cone_without_rolling_the_tool():
    task, _ = build_task(LoadScenario(STEADY_HAND))
    k = task.context.kinematics(task.tip)
    twist = task.intent(0.0, {task.tip.name: k}, 0)
    omega, d, axis = twist[:3], task.direction_W, k.axis_W
    rate = 2.0 * math.pi / task.config.sweep_period
    assert omega @ axis == pytest.approx(0.0, abs=1e-15)  # no roll
    np.testing.assert_allclose(np.cross(omega, axis), rate * np.cross(d, axis), atol=1e-15)
    np.testing.assert_array_equal(twist[3:], 0.0)  # the tip stays put


def test_sweep_revolutions_counts_net_turns_around_the_direction():
    d = -PAPER_D_A
    task_angle = math.radians(15)
    e1 = np.cross(d, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    theta = np.linspace(0.0, 3.0 * math.pi, 400)
    axes = [
        math.cos(task_angle) * d + math.sin(task_angle) * (math.cos(t) * e1 + math.sin(t) * e2)
        for t in theta
    ]
    assert sweep_revolutions(axes, d) == pytest.approx(1.5, abs=1e-9)
    assert sweep_revolutions(axes[::-1], d) == pytest.approx(1.5, abs=1e-9)
    assert sweep_revolutions(axes[:50] + axes[49::-1], d) == pytest.approx(0.0, abs=1e-9)


def test_metrics_come_from_the_joint_positions():
    task, kinematics, log, q0 = brief_trial(STEADY_HAND)
    metrics = task.metrics(held_still(log, q0), kinematics)
    np.testing.assert_allclose(metrics["pivot_error"].values, 0.0, atol=1e-6)
    np.testing.assert_allclose(metrics["cone_angle_error"].values, 0.0, atol=1e-6)
    # Moving the stage 1 mm along x moves the tip 1 mm off P_t and leaves the axis alone.
    q = q0.copy()
    q[0] += 1e-3
    metrics = task.metrics(held_still(log, q), kinematics)
    np.testing.assert_allclose(metrics["pivot_error"].values, 1.0, atol=1e-6)
    np.testing.assert_allclose(metrics["cone_angle_error"].values, 0.0, atol=1e-6)
    assert metrics["pivot_error"].unit == "mm"
    assert metrics["cone_angle_error"].unit == "deg"
    assert metrics["cone_revolutions"].group == "values"


@pytest.mark.parametrize("path", [STEADY_HAND, SERIAL_ARM])
def test_a_dynamic_revolution_meets_the_targets(path, tmp_path):
    result = short_run(path)
    m = result.metrics
    assert m["status_counts"] == {}, m["status_counts"]  # no hold
    pivot, cone = m["errors"]["pivot_error"], m["errors"]["cone_angle_error"]
    assert pivot["mean"] <= 0.01  # mm: the paper's 0.01 ± 0.01 mm
    assert cone["mean"] <= 0.03  # deg: the paper's 0.03 ± 0.02 deg
    assert pivot["max"] <= 0.1  # within ε
    assert cone["max"] <= 0.2
    assert m["values"]["cone_revolutions"]["mean"] >= 1.0
    figure = tmp_path / "fig22_8.png"
    sim = result.simulations[0]
    sim.task.plot(result.logs, Kinematics(sim.model.plant), figure)
    assert figure.stat().st_size > 20_000


def test_an_arm_its_servo_cannot_hold_holds_once_it_leaves_the_pivots_capture():
    """Soft gains and no gravity compensation: the arm sags off the pivot. Stepping on from
    each reading had followed it 126 mm off in 0.5 s with every tick OK; the tick now holds
    (FIXTURE_LOST) once the pivot is beyond its 2 mm capture, and the arm settles near it."""
    scenario = LoadScenario(SERIAL_ARM)
    soft = dataclasses.replace(scenario.plant.pd, revolute_kp=2.0e3, revolute_kd=100.0)
    plant = dataclasses.replace(scenario.plant, pd=soft, gravity_compensation=False)
    m = short_run(SERIAL_ARM, duration=0.5, plant=plant).metrics
    assert list(m["status_counts"]) == ["fixture_lost"], m["status_counts"]
    first = m["first_reports"]["fixture_lost"]
    assert first["fixtures"] == ["pivot"]
    assert re.match(
        r"the robot is 2\.\d+ mm outside fixture 'pivot' \(tolerance 0\.1 mm\), "
        r"beyond its capture distance \(2 mm\)",
        first["message"],
    ), first["message"]
    assert m["errors"]["pivot_error"]["max"] < 25.0  # mm: the static sag at the hold


def test_the_serial_arm_needs_its_stiff_servo():
    """With the default revolute gains the sweep's inertial torques spoil the pivot."""
    scenario = LoadScenario(SERIAL_ARM)
    soft = dataclasses.replace(scenario.plant.pd, revolute_kp=2.0e3, revolute_kd=40.0)
    scenario.plant = dataclasses.replace(scenario.plant, pd=soft)
    result = short_run(SERIAL_ARM, duration=1.0, plant=scenario.plant)
    assert result.metrics["errors"]["pivot_error"]["mean"] > 0.05  # mm, vs ≤ 0.01 stiff
