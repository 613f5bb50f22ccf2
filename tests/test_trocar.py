"""The laparoscopic trocar task: the shaft through the port, the tip steered inside the body."""

import math
import re

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load

from vf_drake.errors import ScenarioError
from vf_drake.safety import Status
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import Kinematics, RunScenario

from scenario_tasks import ControllerAlone, brief_trial, build_task, held_still

TROCAR = "diagrams/trocar.yaml"


def test_the_scenario_starts_through_the_skin_blocks_port():
    task, model = build_task(LoadScenario(TROCAR))
    context = model.plant.CreateDefaultContext()
    port = model.plant.GetFrameByName("port").CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(task.port_W, port, atol=1e-15)
    fixtures = task.phases()[0].fixtures
    assert [type(f).__name__ for f in fixtures] == ["PassThroughPoint", "FollowInput"]
    assert fixtures[0].tolerance == 1e-4
    k0 = task.context.kinematics(task.tip)
    assert fixtures[0].error(k0) < 1e-6
    assert -fixtures[0].axis_offset(k0) == pytest.approx(0.04, abs=1e-6)  # 40 mm deep
    assert k0.axis_W[2] == pytest.approx(-1.0, abs=1e-9)  # entering straight down


def test_a_start_that_misses_the_port_is_refused_with_one_that_enters_it():
    scenario = LoadScenario(TROCAR)
    scenario.robot.initial_positions = {"joint_2": 0.7, "joint_4": -1.4, "joint_6": 1.0}
    with pytest.raises(ScenarioError) as raised:
        build_task(scenario)
    message = str(raised.value)
    assert message.startswith(
        "field 'robot.initial_positions': the tool does not start through the port (the port is "
    )
    assert message.endswith(
        "(the nearest configuration entering the port along task.entry_direction, 40 mm deep), "
        "or set task.start: as_given"
    )
    suggested = yaml_load(data=re.search(r"set it to (\{.*?\})", message).group(1))
    scenario.robot.initial_positions = {k: float(v) for k, v in suggested.items()}
    task, _ = build_task(scenario)
    k0 = task.context.kinematics(task.tip)
    assert task.phases()[0].fixtures[0].error(k0) < 1e-6


def test_a_port_out_of_reach_is_named():
    scenario = LoadScenario(TROCAR)
    scenario.robot.initial_positions = {"joint_2": 0.7, "joint_4": -1.4, "joint_6": 1.0}
    scenario.task.port_frame = ""
    scenario.task.port = [3.0, 0.0, 0.3]  # 3 m from the base: beyond the arm's reach
    with pytest.raises(
        ScenarioError,
        match=re.escape(
            "no configuration within the joint limits enters the port so, or set task.start: "
            "as_given"
        ),
    ):
        build_task(scenario)


def test_the_intended_path_is_a_figure_eight_from_the_start():
    task, _ = build_task(LoadScenario(TROCAR))
    c = task.config
    point, _ = task.target(0.0)
    np.testing.assert_allclose(point, task.start_W, atol=1e-15)
    times = np.linspace(0.0, c.path_period, 2001)
    points = np.array([task.target(t)[0] for t in times]) - task.start_W
    depth = points @ task.entry_axis_W
    lateral = points - np.outer(depth, task.entry_axis_W)
    B = task._basis
    assert np.ptp(lateral @ B[:, 0]) == pytest.approx(2 * c.path_radius, rel=1e-4)
    assert np.ptp(lateral @ B[:, 1]) == pytest.approx(c.path_radius, rel=1e-4)
    assert depth.min() == pytest.approx(0.0, abs=1e-12)
    assert depth.max() == pytest.approx(c.depth_amplitude, rel=1e-6)
    np.testing.assert_allclose(points[-1], 0.0, atol=1e-12)  # a closed loop
    # The velocity is the path's derivative.
    t, dt = 1.3, 1e-6
    finite = (task.target(t + dt)[0] - task.target(t - dt)[0]) / (2 * dt)
    np.testing.assert_allclose(task.target(t)[1], finite, atol=1e-8)


def test_the_surgeon_aims_at_the_moving_target():
    task, _ = build_task(LoadScenario(TROCAR))
    k = task.context.kinematics(task.tip)
    k.p_WF = k.p_WF + [0.001, 0.0, 0.0]  # the tip 1 mm off the intended point
    twist = task.intent(0.0, {task.tip.name: k}, 0)
    _, velocity = task.target(0.0)
    np.testing.assert_array_equal(twist[:3], 0.0)  # no rotation: the port decides it
    gain = task.config.steer_gain
    np.testing.assert_allclose(twist[3:], velocity - gain * np.array([0.001, 0, 0]), atol=1e-15)


def test_metrics_come_from_the_joint_positions():
    task, kinematics, log, q0 = brief_trial(TROCAR)
    m = task.metrics(held_still(log, q0), kinematics)
    np.testing.assert_allclose(m["port_error"].values, 0.0, atol=1e-4)  # mm
    np.testing.assert_allclose(m["insertion_depth"].values, 40.0, atol=1e-3)
    assert m["tip_path_length"].values[0] == pytest.approx(0.0, abs=1e-9)
    assert m["tip_excursion"].values[0] == pytest.approx(0.0, abs=1e-9)
    intended = np.array([task.target(t)[0] for t in log.t])
    np.testing.assert_allclose(
        m["tip_path_error"].values, np.linalg.norm(intended - task.start_W, axis=1) * 1e3
    )
    # Turning joint 1 swings the whole tool sideways: the port leaves the axis by ≈ r·Δθ.
    q = q0.copy()
    q[0] += 1e-3
    m = task.metrics(held_still(log, q), kinematics)
    k0 = task.context.kinematics(task.tip)
    radius = math.hypot(*k0.p_WF[:2])
    assert m["port_error"].values[0] == pytest.approx(radius * 1e-3 * 1e3, rel=0.01)
    assert {m[n].group for n in ("tip_path_length", "tip_excursion", "insertion_depth")} == {
        "values"
    }


@pytest.mark.parametrize("representation", ["exact", "polyhedral"])
def test_the_port_holds_while_the_tip_is_steered_on_the_dynamic_arm(representation, tmp_path):
    scenario = LoadScenario(TROCAR, duration=2.5)
    scenario.task.representation = representation
    result = RunScenario(scenario, trials=1, progress=False)
    m = result.metrics
    assert scenario.plant.mode == "dynamic"
    assert m["status_counts"] == {}, m["status_counts"]
    assert m["errors"]["port_error"]["max"] <= 0.1  # mm: within ε
    assert m["errors"]["tip_path_error"]["mean"] < 1.0  # mm: the tip goes where it is steered
    assert m["values"]["tip_excursion"]["mean"] > 6.0  # mm, of the 8 mm figure-eight
    assert 35.0 < m["values"]["insertion_depth"]["mean"] < 50.0
    if representation == "exact":
        figure = tmp_path / "trocar.png"
        sim = result.simulations[0]
        sim.task.plot(result.logs, Kinematics(sim.model.plant), figure)
        assert figure.stat().st_size > 20_000


def _SoftServoFromTheCommand(*, kp: float, kd: float, duration: float):
    """The trocar task on the dynamic arm with servo gains kp, kd, stepping from the command."""
    scenario = LoadScenario(
        "diagrams/trocar.yaml",
        duration=duration,
        settings=[f"plant.pd={{revolute_kp: {kp}, revolute_kd: {kd}}}", "plant.step_from=command"],
    )
    return RunScenario(scenario, trials=1, progress=False)


def test_stepping_from_the_command_the_fixture_metrics_score_the_robot_not_the_command():
    """A soft servo lags its commands off the port. Stepping from the command, the logged
    errors are the command's (on the port); the fixture metrics and ``beyond_tolerance``
    had read those — "nothing beyond", with the robot's port 0.77 mm out of its 0.1 mm."""
    result = _SoftServoFromTheCommand(kp=2.0e3, kd=100.0, duration=0.8)
    m = result.metrics
    log = result.logs[0]
    assert log.meta["fixtures"][0] == "port"
    logged = np.nanmax(np.abs(log.fixture_errors[:, 0])) * 1e3  # mm: the command's
    robot = m["errors"]["port_error"]["max"]  # mm: the task's own, from the robot's q
    assert logged < 0.1 < robot
    assert m["errors"]["fixture.port"]["max"] == pytest.approx(robot, rel=1e-6)
    assert m["beyond_tolerance"]["port"]["max"] == pytest.approx(robot - 0.1, rel=1e-6)


def test_stepping_from_the_command_a_servo_that_lags_off_the_port_holds():
    """A servo so soft that the arm lags off the port beyond its 2 mm capture, but within
    ``resync_steps`` of its commands: the step starts at the command, which is on the port.
    Seen from there, nothing was lost (the port 2.26 mm beyond its tolerance, every tick OK);
    the watch now reads the robot's own errors too, and holds within a check of leaving."""
    result = _SoftServoFromTheCommand(kp=2.0e2, kd=20.0, duration=0.4)
    m = result.metrics
    log = result.logs[0]
    # m: the step's start stays at about the port's 0.1 mm tolerance.
    assert np.nanmax(np.abs(log.fixture_errors[:, 0])) < 1.5e-4
    assert list(m["status_counts"]) == ["fixture_lost"], m["status_counts"]
    assert "outside fixture 'port'" in m["first_reports"]["fixture_lost"]["message"]
    # mm: within the capture (2 mm beyond the 0.1 mm tolerance) but for one check's lag.
    assert 2.1 < m["errors"]["port_error"]["max"] < 2.5


def test_stepping_from_the_command_ahead_of_a_robot_20_ms_behind_keeps_it_on_the_port():
    """The arm's reading 20 ticks behind its command, the tip steered sideways at 30 mm/s. The
    step starts on the way from the reading to the command: clamped joint by joint toward the
    reading, the start had been off both, and the arm had gone 3.7 mm off its 0.1 mm port."""
    arm = ControllerAlone("diagrams/trocar.yaml", step_from="command")
    sent = [arm.Start([0, 0, 0, 0, 0.03, 0])] * 21
    worst = 0.0
    for _ in range(600):
        command, code, _ = arm.Tick(sent[-21])  # what the robot reached
        assert code == Status.OK
        sent.append(command)
        worst = max(worst, abs(arm.controller.problem.Errors(sent[-21])[0][0]))
    assert worst < 1e-4  # m: the robot's port error within its tolerance all along
