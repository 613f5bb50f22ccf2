"""ForceSensor: the F/T reading, tare, admittance, tremor filter and validity."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from vf_drake.diagram import MakeControlModel
from vf_drake.errors import ModelError, ScenarioError
from vf_drake.inputs.config import ForceSensorConfig
from vf_drake.inputs.force_sensor import ForceSensor, TremorFilter
from vf_drake.inputs.surgeon import HandOnHandle
from vf_drake.kinematics import TaskFrame
from vf_drake.scenario import LoadScenario

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
H = 1e-3
QUIET = dict(force_noise=0.0, torque_noise=0.0, force_bias=[0.0] * 3, torque_bias=[0.0] * 3)


@pytest.fixture(scope="module")
def model():
    """The steady hand with the straight tool, at q0 (tool pointing down)."""
    return MakeControlModel(LoadScenario(DIAGRAMS / "virtual_rcm.yaml"))


TIP = TaskFrame("tool_tip", "tool_tip")


def run_sensor(model, config, wrench, duration, *, seed=0, q=None):
    """Feeds a constant world wrench at q (default q0); returns the logs and the sensor."""
    plant = model.plant
    q = model.q0 if q is None else q
    builder = DiagramBuilder()
    sensor = builder.AddSystem(ForceSensor(plant, TIP, config, period=H))
    source = builder.AddSystem(ConstantVectorSource(np.asarray(wrench, dtype=float)))
    state = builder.AddSystem(ConstantVectorSource(np.r_[q, np.zeros(plant.num_velocities())]))
    builder.Connect(source.get_output_port(), sensor.GetInputPort("wrench"))
    builder.Connect(state.get_output_port(), sensor.GetInputPort("robot_state"))
    logs = {
        name: LogVectorOutput(sensor.GetOutputPort(name), builder, publish_period=H)
        for name in ("user_input", "user_input_valid", "measured_wrench")
    }
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(duration)
    return {name: log.FindLog(context).data().T for name, log in logs.items()}


def sensor_pose(model):
    context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(context, model.q0)
    X_WS = model.plant.GetFrameByName("ft_sensor").CalcPoseInWorld(context)
    X_WC = model.plant.GetFrameByName("tool_tip").CalcPoseInWorld(context)
    return X_WS, X_WC


def test_tremor_filter_passes_slow_motion_and_removes_tremor():
    """The default 2 Hz, 2nd-order Butterworth: unit gain below 1 Hz, ≥ 24 dB down at 8 Hz."""
    for hz, low, high in ((0.3, 0.98, 1.02), (8.0, 0.0, 10 ** (-24 / 20)), (12.0, 0.0, 0.03)):
        builder = DiagramBuilder()
        sine = builder.AddSystem(Sine(np.ones(6), np.full(6, 2 * math.pi * hz), np.zeros(6)))
        tremor_filter = builder.AddSystem(TremorFilter(2.0, 2, H))
        builder.Connect(sine.get_output_port(0), tremor_filter.get_input_port())
        log = LogVectorOutput(tremor_filter.get_output_port(), builder, publish_period=H)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.AdvanceTo(6.0)
        y = log.FindLog(simulator.get_context()).data()[:, 3000:]  # after the transient
        gain = np.max(np.abs(y), axis=1)
        assert np.all((gain >= low) & (gain <= high)), (hz, gain)


def test_tremor_filter_cutoff_must_be_below_nyquist():
    with pytest.raises(ScenarioError) as e:
        TremorFilter(600.0, 2, H)
    assert str(e.value) == (
        "field 'input.force.cutoff_hz': must be in (0, 500) Hz (the Nyquist frequency of the "
        "0.001 s period); got 600.0"
    )


def test_admittance_of_a_handle_force_translates_the_tool(model):
    """A pure force f at the handle moves the tip at k_v f (no rotation), after the filter."""
    config = replace(ForceSensorConfig(), **QUIET)
    f = np.array([0.5, -0.25, 1.0])
    data = run_sensor(model, config, np.r_[0, 0, 0, f], 3.0)
    np.testing.assert_allclose(
        data["user_input"][-1], np.r_[0, 0, 0, config.admittance_linear * f], atol=1e-9
    )
    assert np.all(data["user_input_valid"] == 1.0)


def test_admittance_of_a_handle_torque_pivots_about_the_handle(model):
    """A pure torque τ turns the tool at k_ω τ about the handle: the tip moves at ω × p_SC."""
    config = replace(ForceSensorConfig(), **QUIET)
    tau = np.array([0.02, 0.01, -0.03])
    data = run_sensor(model, config, np.r_[tau, 0, 0, 0], 3.0)
    X_WS, X_WC = sensor_pose(model)
    omega = config.admittance_angular * tau
    v_tip = np.cross(omega, X_WC.translation() - X_WS.translation())
    np.testing.assert_allclose(data["user_input"][-1], np.r_[omega, v_tip], atol=1e-9)
    assert np.linalg.norm(v_tip) > 1e-3  # the lever arm matters (0.16 m to the tip)


def test_measured_wrench_is_in_sensor_axes(model):
    """The reading is the applied wrench re-expressed in the sensor's axes, R_SW W."""
    config = replace(ForceSensorConfig(), **QUIET)
    W = np.array([0.01, 0.02, -0.03, 1.0, 2.0, 3.0])
    data = run_sensor(model, config, W, 0.01)
    R_SW = sensor_pose(model)[0].rotation().inverse().matrix()
    expected = np.r_[R_SW @ W[:3], R_SW @ W[3:]]
    np.testing.assert_allclose(data["measured_wrench"][-1], expected, atol=1e-12)
    assert not np.allclose(expected, W)  # the tool is tilted at q0: the axes differ


def test_tare_removes_the_bias(model):
    config = replace(ForceSensorConfig(), force_noise=0.0, torque_noise=0.0)
    tared = run_sensor(model, config, np.zeros(6), 1.0)
    np.testing.assert_allclose(tared["measured_wrench"], 0.0, atol=1e-15)
    np.testing.assert_allclose(tared["user_input"], 0.0, atol=1e-15)
    untared = run_sensor(model, replace(config, tare=False), np.zeros(6), 1.0)
    bias = np.r_[config.torque_bias, config.force_bias]
    np.testing.assert_allclose(untared["measured_wrench"][-1], bias, atol=1e-15)
    assert np.linalg.norm(untared["user_input"][-1][3:]) > 1e-5  # an untared bias drifts the tool


def test_noise_has_the_configured_standard_deviation_and_is_seeded(model):
    config = replace(ForceSensorConfig(), tare=False, force_bias=[0.0] * 3, torque_bias=[0.0] * 3)
    a = run_sensor(model, config, np.zeros(6), 3.0, seed=1)["measured_wrench"]
    b = run_sensor(model, config, np.zeros(6), 3.0, seed=1)["measured_wrench"]
    c = run_sensor(model, config, np.zeros(6), 3.0, seed=2)["measured_wrench"]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    std = np.std(a, axis=0)
    np.testing.assert_allclose(std[:3], config.torque_noise, rtol=0.1)
    np.testing.assert_allclose(std[3:], config.force_noise, rtol=0.1)
    # One sample per period: consecutive readings are independent.
    assert abs(np.corrcoef(a[:-1, 3], a[1:, 3])[0, 1]) < 0.1


def test_noise_is_filtered(model):
    """The tremor filter also smooths the sensor noise: the command's noise drops ≥ 10×."""
    config = replace(ForceSensorConfig(), tare=False, force_bias=[0.0] * 3, torque_bias=[0.0] * 3)
    data = run_sensor(model, config, np.zeros(6), 3.0, seed=3)
    raw = config.admittance_linear * config.force_noise
    assert np.std(data["user_input"][500:, 3:]) < raw / 10


@pytest.mark.parametrize(
    "wrench",
    [[0, 0, 0, np.nan, 0, 0], [0, 0, 0, 40.0, 0, 0], [0.6, 0, 0, 0, 0, 0]],
    ids=["nan", "force_over_range", "torque_over_range"],
)
def test_invalid_reading_clears_the_flag_and_commands_nothing(model, wrench):
    config = replace(ForceSensorConfig(), **QUIET)
    data = run_sensor(model, config, wrench, 0.5)
    assert np.all(data["user_input_valid"] == 0.0)
    np.testing.assert_array_equal(data["user_input"], 0.0)


def test_hand_on_handle_inverts_the_admittance(model):
    """The surgeon's hand pushes so that the sensor commands the twist it wants (bent pose)."""
    plant = model.plant
    config = replace(ForceSensorConfig(), **QUIET)
    q = model.q0.copy()
    q[3], q[4] = 0.2, -0.15  # rcm_a, rcm_b: tilt the tool so no axis lines up with the world
    twist = np.array([0.1, -0.05, 0.2, 0.003, -0.002, 0.001])
    builder = DiagramBuilder()
    hand = builder.AddSystem(
        HandOnHandle(
            plant,
            TIP,
            TaskFrame("s", "ft_sensor"),
            config.admittance_linear,
            config.admittance_angular,
        )
    )
    sensor = builder.AddSystem(ForceSensor(plant, TIP, config, period=H))
    source = builder.AddSystem(ConstantVectorSource(twist))
    state = builder.AddSystem(ConstantVectorSource(np.r_[q, np.zeros(plant.num_velocities())]))
    builder.Connect(source.get_output_port(), hand.GetInputPort("twist"))
    builder.Connect(state.get_output_port(), hand.GetInputPort("robot_state"))
    builder.Connect(state.get_output_port(), sensor.GetInputPort("robot_state"))
    builder.Connect(hand.GetOutputPort("wrench"), sensor.GetInputPort("wrench"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(3.0)
    out = sensor.GetOutputPort("user_input").Eval(
        sensor.GetMyContextFromRoot(simulator.get_context())
    )
    np.testing.assert_allclose(out, twist, rtol=1e-6, atol=1e-12)


def test_missing_sensor_frame_is_a_clear_error(model):
    config = replace(ForceSensorConfig(), sensor_frame="no_such_frame")
    with pytest.raises(ModelError) as e:
        ForceSensor(model.plant, TIP, config, period=H)
    assert str(e.value).startswith("no body or frame named 'no_such_frame' in the plant")
    assert "'ft_sensor'" in str(e.value)
