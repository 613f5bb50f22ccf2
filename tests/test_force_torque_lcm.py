"""A real F/T sensor over LCM: its readings drive the tool, its silence holds it, its handle's
weight is not a push."""

import copy
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_force_torque
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from vf_drake.diagram import BuildSimulation, MakeControlModel
from vf_drake.errors import FixtureError, ScenarioError
from vf_drake.inputs.config import ForceSensorConfig
from vf_drake.inputs.force_sensor import ForceSensor
from vf_drake.inputs.force_torque_lcm import LcmForceTorqueReceiver, MakeForceTorqueMessage
from vf_drake.kinematics import TaskFrame
from vf_drake.safety import Status
from vf_drake.scenario import CheckScenario, LoadScenario, LoadScenarioText

from free_task import FREE_TASK, free_scenario, joint_positions, start

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
H = 1e-3
TIP = TaskFrame("tool_tip", "tool_tip")
BIAS = np.array([2e-4, -1e-4, 1e-4, 0.3, -0.2, 0.4])  # [τ; f] (N·m, N), sensor axes
PAYLOAD = dict(payload_mass=0.2, payload_com=[0.0, 0.01, 0.05])  # a 200 g handle


def payload_weight_S(plant, q, mass, com):
    """[τ; f] the payload's weight puts on the sensor, in its axes (the test's own model)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    R_WS = plant.GetFrameByName("ft_sensor").CalcPoseInWorld(context).rotation().matrix()
    f_S = R_WS.T @ (mass * plant.gravity_field().gravity_vector())
    return np.r_[np.cross(com, f_S), f_S]


def hand_reading_S(plant, q, f_W):
    """What the sensor reads with the hand pushing f_W (N, world) and no torque, at q."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    R_WS = plant.GetFrameByName("ft_sensor").CalcPoseInWorld(context).rotation().matrix()
    return np.r_[np.zeros(3), R_WS.T @ f_W]


class SensorRig:
    """The free-following task with its F/T sensor on LCM (memq://), published to by hand."""

    def __init__(self, **force):
        scenario = free_scenario()
        scenario.input.force = replace(
            scenario.input.force, source="lcm", lcm_url="memq://", **PAYLOAD, **force
        )
        CheckScenario(scenario)
        self.f = scenario.input.force
        self.sim = BuildSimulation(scenario, input_source="force")
        self.plant = self.sim.model.plant
        self.sensor = self.sim.diagram.GetSubsystemByName("input")
        self.simulator = start(self.sim, scenario)

    def q(self):
        return joint_positions(self.sim, self.simulator)

    def reading(self, f_W=(0.0, 0.0, 0.0)):
        """The raw reading now: the hand's push, the handle's weight and the bias."""
        q = self.q()
        weight = payload_weight_S(self.plant, q, self.f.payload_mass, self.f.payload_com)
        return hand_reading_S(self.plant, q, np.asarray(f_W)) + weight + BIAS

    def run(self, until, f_W=None, reading=None):
        """Steps one ms at a time, publishing the reading of ``f_W`` (or ``reading(t)``: a
        reading, or raw bytes to publish as they are) before each step; neither: silence."""
        t = self.simulator.get_context().get_time()
        while t < until - 1e-9:
            if f_W is not None or reading is not None:
                value = reading(t) if reading else self.reading(f_W)
                data = value if isinstance(value, bytes) else None
                data = data or MakeForceTorqueMessage(value, t + H).encode()
                self.sensor.lcm.Publish(self.f.channel, data)
            t += H
            self.simulator.AdvanceTo(t)

    def status(self) -> Status:
        controller = self.sim.controller
        context = controller.GetMyContextFromRoot(self.simulator.get_context())
        return Status(int(controller.GetOutputPort("status").Eval(context)[0]))

    def message(self) -> str:
        """The last tick's report's message."""
        controller = self.sim.controller
        context = controller.GetMyContextFromRoot(self.simulator.get_context())
        return controller.GetOutputPort("status_report").Eval(context).message

    def tip(self):
        context = self.plant.CreateDefaultContext()
        self.plant.SetPositions(context, self.q())
        return self.plant.GetFrameByName("tool_tip").CalcPoseInWorld(context).translation()


def test_the_tool_follows_a_real_sensor_and_holds_when_it_falls_silent():
    rig = SensorRig()
    q0, tip0 = rig.q(), rig.tip()
    rig.run(0.02)  # nothing on the channel yet
    assert rig.status() == Status.INPUT_INVALID
    invalid = "the user input is invalid or stale: "
    assert rig.message() == invalid + "no fresh F/T reading (missing or stale)"
    np.testing.assert_array_equal(rig.q(), q0)

    rig.run(0.05, f_W=np.zeros(3))  # the hand off the handle: 50 ms of readings are the tare
    assert rig.status() == Status.INPUT_INVALID
    assert rig.message().startswith(invalid + "the F/T sensor is taring (")
    rig.run(0.1, f_W=np.zeros(3))
    assert rig.status() == Status.OK
    assert np.linalg.norm(rig.tip() - tip0) < 1e-9  # tared: the handle's weight is no push

    push = np.array([0.5, 0.0, 0.0])  # N, world
    rig.run(0.8, f_W=push)
    before, t0 = rig.tip(), rig.simulator.get_context().get_time()
    rig.run(1.1, f_W=push)
    velocity = (rig.tip() - before) / (rig.simulator.get_context().get_time() - t0)
    # The admittance: v = k_v f (the tremor filter has settled; no torque, so C moves as S).
    np.testing.assert_allclose(velocity, rig.f.admittance_linear * push, atol=2e-5)

    rig.run(1.1 + rig.f.timeout + 2 * H)  # the sensor falls silent past its timeout
    assert rig.status() == Status.INPUT_INVALID
    held = rig.q()
    rig.run(1.2)
    np.testing.assert_array_equal(rig.q(), held)

    rig.run(1.4, f_W=push)  # readings again: it moves on
    assert rig.status() == Status.OK
    assert np.linalg.norm(rig.q() - held) > 1e-5


@pytest.mark.parametrize(
    "bad, why",
    [
        (np.r_[np.nan, np.zeros(5)], "the F/T reading is not finite (tx nan)"),
        (
            np.r_[np.zeros(3), 100.0, 0.0, 0.0],
            "the F/T reading is beyond the sensor's range (fx 100 N, range ±",
        ),
    ],
    ids=["nan", "force_over_range"],
)
def test_a_bad_reading_holds_the_robot_and_says_why(bad, why):
    rig = SensorRig()
    rig.run(0.05, f_W=np.zeros(3))
    rig.run(0.3, f_W=np.array([0.0, 0.5, 0.0]))
    assert rig.status() == Status.OK
    rig.run(0.302, reading=lambda t: bad)
    assert rig.status() == Status.INPUT_INVALID
    assert rig.message().startswith(f"the user input is invalid or stale: {why}"), rig.message()
    held = rig.q()
    rig.run(0.35, reading=lambda t: bad)
    np.testing.assert_array_equal(rig.q(), held)


def test_a_message_that_does_not_decode_goes_stale_and_holds_then_resumes():
    rig = SensorRig()
    rig.run(0.05, f_W=np.zeros(3))
    rig.run(0.3, f_W=np.array([0.0, 0.5, 0.0]))
    assert rig.status() == Status.OK
    rig.run(0.5, reading=lambda t: b"\x00not a force-torque message")
    assert rig.status() == Status.INPUT_INVALID
    rig.run(0.8, f_W=np.array([0.0, 0.5, 0.0]))
    assert rig.status() == Status.OK


def test_a_frozen_driver_repeating_one_timestamp_goes_stale():
    """Messages that keep coming with the same timestamp are one old reading."""
    rig = SensorRig()
    rig.run(0.05, f_W=np.zeros(3))
    frozen = MakeForceTorqueMessage(rig.reading(np.array([0.5, 0.0, 0.0])), 0.05)
    t = rig.simulator.get_context().get_time()
    while t < 0.05 + rig.f.timeout + 3 * H:
        rig.sensor.lcm.Publish(rig.f.channel, frozen.encode())
        t += H
        rig.simulator.AdvanceTo(t)
    assert rig.status() == Status.INPUT_INVALID


def sensor_at(plant, config, steps, outputs=("measured_wrench", "user_input", "user_input_valid")):
    """A ForceSensor on LCM ports fed by hand: ``steps`` is [(q, reading, until_s)]; returns its
    ``outputs`` at the end (by default measured_wrench, user_input, user_input_valid)."""
    builder = DiagramBuilder()
    sensor = builder.AddSystem(ForceSensor(plant, TIP, config, period=H))
    simulator = Simulator(builder.Build())
    context = sensor.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    sensor.GetInputPort("reading_valid").FixValue(context, [1.0])
    for q, reading, until in steps:
        sensor.GetInputPort("robot_state").FixValue(
            context, np.r_[q, np.zeros(plant.num_velocities())]
        )
        sensor.GetInputPort("reading").FixValue(context, reading)
        simulator.AdvanceTo(until)
    return tuple(copy.copy(sensor.GetOutputPort(name).Eval(context)) for name in outputs)


def test_the_handles_weight_is_taken_off_as_the_sensor_tilts():
    """Tared upright, then tilted 0.5 rad: the 200 g handle's weight turns in the sensor's axes
    (≈ 0.95 N sideways); with its mass known it is no push, without it the tool drifts."""
    model = MakeControlModel(LoadScenario(DIAGRAMS / "virtual_rcm.yaml"))
    plant, q0 = model.plant, model.q0
    q1 = q0.copy()
    q1[3] += 0.5  # rcm_a: tilt the tool
    mass, com = PAYLOAD["payload_mass"], PAYLOAD["payload_com"]
    steps = [
        (q0, payload_weight_S(plant, q0, mass, com) + BIAS, 0.06),  # the tare's 50 ms
        (q1, payload_weight_S(plant, q1, mass, com) + BIAS, 2.0),
    ]
    config = replace(ForceSensorConfig(), source="lcm", **PAYLOAD)
    measured, user_input, valid = sensor_at(plant, config, steps)
    assert valid[0] == 1.0
    np.testing.assert_allclose(measured, 0.0, atol=1e-12)
    np.testing.assert_allclose(user_input, 0.0, atol=1e-12)

    weightless = replace(config, payload_mass=0.0)
    measured, user_input, _ = sensor_at(plant, weightless, steps)
    assert np.linalg.norm(measured[3:]) > 0.9  # N: the weight's turn, read as a push
    assert np.linalg.norm(user_input[3:]) > 3e-3  # m/s of drift


def test_the_sensor_is_tared_on_still_good_readings_and_invalid_until_then():
    model = MakeControlModel(LoadScenario(DIAGRAMS / "virtual_rcm.yaml"))
    plant, q0 = model.plant, model.q0
    config = replace(ForceSensorConfig(), source="lcm")
    saturated = np.r_[np.zeros(3), 50.0, 0.0, 0.0]
    _, _, valid = sensor_at(plant, config, [(q0, saturated, 0.01)])
    assert valid[0] == 0.0  # a saturated reading is no tare
    steps = [(q0, saturated, 0.01), (q0, BIAS, 0.03)]
    _, _, valid = sensor_at(plant, config, steps)
    assert valid[0] == 0.0  # 20 ms of good readings: not yet the tare's 50
    measured, _, valid = sensor_at(plant, config, [*steps, (q0, BIAS, 0.08)])
    assert valid[0] == 1.0
    np.testing.assert_allclose(measured, 0.0, atol=1e-15)  # the bias is the tare


def test_a_spike_while_taring_is_not_tared():
    """One 5 N reading among the tare's: taken as the tare, it had sent the tool off at
    20 mm/s with nobody on the handle (found by review). The readings spread farther than
    tare_stillness, so the tare begins again after it."""
    model = MakeControlModel(LoadScenario(DIAGRAMS / "virtual_rcm.yaml"))
    plant, q0 = model.plant, model.q0
    config = replace(ForceSensorConfig(), source="lcm")
    spike = BIAS + np.r_[np.zeros(3), 5.0, 0.0, 0.0]
    steps = [(q0, spike, 0.0015), (q0, BIAS, 0.04)]  # the spike is the first reading
    _, _, valid = sensor_at(plant, config, steps)
    assert valid[0] == 0.0  # begun again after it: not yet 50 ms
    measured, user_input, valid = sensor_at(plant, config, [*steps, (q0, BIAS, 0.1)])
    assert valid[0] == 1.0
    np.testing.assert_allclose(measured, 0.0, atol=1e-15)
    np.testing.assert_allclose(user_input, 0.0, atol=1e-15)


def test_a_hand_resting_on_the_handle_is_not_tared():
    """A steady 6 N push at start is as still as a bias: tared, the tool would have driven
    against the hand at 24 mm/s once it let go. Beyond tare_limit the tare begins again, and
    the fault says why, until the hand is off."""
    model = MakeControlModel(LoadScenario(DIAGRAMS / "virtual_rcm.yaml"))
    plant, q0 = model.plant, model.q0
    config = replace(ForceSensorConfig(), source="lcm")
    resting = BIAS + np.r_[np.zeros(3), 6.0, 0.0, 0.0]
    outputs = ("user_input_valid", "user_input_fault")
    valid, fault = sensor_at(plant, config, [(q0, resting, 0.2)], outputs)
    assert valid[0] == 0.0
    assert fault.endswith(
        "the still reading fx 6.3 N is more than a tare takes (±5 N): a hand on the handle? "
        "Take it off, or if that is the sensor's own offset or the handle's weight, "
        "input.force.tare_limit ≥ 6.31 takes it"
    ), fault
    # Untared, nothing is taken off the readings: the refused mean is no tare.
    measured, _ = sensor_at(
        plant, config, [(q0, resting, 0.2)], ("measured_wrench", "user_input_valid")
    )
    np.testing.assert_allclose(measured, resting, atol=1e-12)
    # The hand moves on the handle: the refusal is history, the fault says taring.
    moving = [(q0, resting, 0.2), (q0, BIAS + [0, 0, 0, 3.0, 1.0, 4.0], 0.2015)]
    _, fault = sensor_at(plant, config, moving, outputs)
    assert "more than a tare takes" not in fault and "taring" in fault, fault
    # A handle's torque: the limit is 0.01 m × tare_limit, and the message says so.
    heavy = BIAS + [0.0882, 0, 0, 0, 0, 2.9]
    _, fault = sensor_at(plant, config, [(q0, heavy, 0.2)], outputs)
    assert "tx 0.0884 N·m is more than a tare takes (±0.05 N·m: tare_limit 5 N × 0.01 m)" in fault
    assert fault.endswith("input.force.tare_limit ≥ 8.85 takes it"), fault
    valid, _ = sensor_at(plant, replace(config, tare_limit=8.85), [(q0, heavy, 0.2)], outputs)
    assert valid[0] == 1.0
    steps = [(q0, resting, 0.2), (q0, BIAS, 0.3)]  # the hand lets go
    measured, user_input, valid = sensor_at(plant, config, steps)
    assert valid[0] == 1.0
    np.testing.assert_allclose(measured, 0.0, atol=1e-12)  # the bias alone is the tare
    np.testing.assert_allclose(user_input, 0.0, atol=1e-12)
    # A sensor whose own bias is that large: its tare_limit raised, it is tared.
    valid, fault = sensor_at(plant, replace(config, tare_limit=7.0), [(q0, resting, 0.2)], outputs)
    assert valid[0] == 1.0 and fault == ""


@pytest.mark.parametrize(
    "period, timeout, what", [(0.0, 0.005, "period"), (H, float("nan"), "timeout")]
)
def test_the_receiver_refuses_a_period_or_timeout_not_finite_and_positive(period, timeout, what):
    with pytest.raises(FixtureError, match=f"the F/T reading's {what} must be finite and > 0 s"):
        LcmForceTorqueReceiver(period=period, timeout=timeout)


def test_the_receiver_decodes_torque_first_and_ages_its_readings():
    receiver = LcmForceTorqueReceiver(period=H, timeout=0.005)
    simulator = Simulator(receiver)
    context = simulator.get_mutable_context()
    port = receiver.GetInputPort("message")
    port.FixValue(context, lcmt_force_torque())  # the subscriber's default: nothing yet
    simulator.Initialize()
    assert np.all(np.isnan(receiver.GetOutputPort("reading").Eval(context)))
    assert receiver.GetOutputPort("reading_valid").Eval(context)[0] == 0.0

    message = MakeForceTorqueMessage([1, 2, 3, 4, 5, 6], 0.001)
    assert (message.tx, message.tz, message.fx, message.fz) == (1, 3, 4, 6)
    port.FixValue(context, message)
    np.testing.assert_array_equal(
        receiver.GetOutputPort("reading").Eval(context), [1, 2, 3, 4, 5, 6]
    )
    simulator.AdvanceTo(0.004)
    assert receiver.GetOutputPort("reading_valid").Eval(context)[0] == 1.0
    simulator.AdvanceTo(0.0075)  # no new timestamp for more than the timeout
    assert receiver.GetOutputPort("reading_valid").Eval(context)[0] == 0.0
    port.FixValue(context, MakeForceTorqueMessage([1, 2, 3, 4, 5, 6], 0.007))
    assert receiver.GetOutputPort("reading_valid").Eval(context)[0] == 1.0


@pytest.mark.parametrize(
    "force, field, says",
    [
        ("{source: ros}", "input.force.source", "'simulated' or 'lcm'"),
        ("{source: lcm, lcm_url: 'udp://239.255.76.67:7667'}", "input.force.lcm_url", "udpm"),
        ("{source: lcm, timeout: 0}", "input.force.timeout", "> 0"),
        ("{source: lcm, channel: ''}", "input.force.channel", "LCM channel"),
        ("{payload_mass: -0.1}", "input.force.payload_mass", "≥ 0"),
        ("{payload_com: [0, 0]}", "input.force.payload_com", "3 finite numbers"),
    ],
)
def test_bad_sensor_settings_fail_with_one_line_naming_the_field(force, field, says):
    text = FREE_TASK + f"input: {{source: force, force: {force}}}\n"
    with pytest.raises(ScenarioError) as e:
        CheckScenario(LoadScenarioText(text))
    message = str(e.value)
    assert f"field '{field}'" in message and says in message
    assert "\n" not in message


def test_a_master_over_lcm_with_a_bad_url_fails_on_load():
    text = FREE_TASK + "input: {source: master, master: {source: lcm, lcm_url: 'mem://'}}\n"
    with pytest.raises(ScenarioError, match=r"field 'input\.master\.lcm_url'"):
        CheckScenario(LoadScenarioText(text))


def test_a_robot_state_not_finite_makes_the_reading_invalid_without_aborting():
    """Fed the measured state, which reads NaN while it is stale over LCM, the sensor had
    passed it to Drake's SetPositions, which aborts the process (found by review)."""
    model = MakeControlModel(LoadScenario(DIAGRAMS / "virtual_rcm.yaml"))
    plant, q0 = model.plant, model.q0
    config = replace(ForceSensorConfig(), source="lcm")
    stale = np.full_like(q0, np.nan)
    steps = [(q0, BIAS, 0.06), (stale, BIAS, 0.07)]
    _, user_input, valid = sensor_at(plant, config, steps)
    assert valid[0] == 0.0  # the controller holds on it
    assert np.all(np.isfinite(user_input))
    _, _, valid = sensor_at(plant, config, [*steps, (q0, BIAS, 0.08)])
    assert valid[0] == 1.0  # and good again with the state
