"""Every input source feeds one contract; stale or invalid input holds the robot, closed loop."""

import msgpack
import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.controller import VirtualFixtureController
from vf_drake.diagram import BuildSimulation, MakeControlModel
from vf_drake.fixtures import JointLimits
from vf_drake.inputs.config import INPUT_SOURCES
from vf_drake.inputs.force_sensor import ForceSensor
from vf_drake.inputs.joystick import PAUSE_BUTTON
from vf_drake.inputs.master import MakeMasterMessage
from vf_drake.inputs.surgeon import HandOnHandle, SimulatedSurgeon
from vf_drake.kinematics import TaskFrame
from vf_drake.robot_systems import KinematicRobot
from vf_drake.safety import Status
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario
from vf_drake.tasks import MakeTask, TaskContext

from free_task import (
    V_INTENT,
    W_INTENT,
    assert_holds_then_resumes,
    free_scenario,
    joint_positions,
    start,
)

SCENARIOS = sorted(p.stem for p in DIAGRAMS_DIR.glob("*.yaml"))


@pytest.mark.parametrize("source", INPUT_SOURCES)
def test_every_source_commands_the_intended_twist_in_the_same_frame_and_units(source):
    """[ω; v] of the command frame, world, rad/s and m/s — whatever the device."""
    result = RunScenario(free_scenario(), input_source=source, progress=False)
    log = result.logs[0]
    late = log.t >= 1.0  # after the force sensor's filter has settled
    assert np.all(log.input_valid == 1.0)
    mean = np.mean(log.user_input[late], axis=0)
    np.testing.assert_allclose(mean[:3], W_INTENT, atol=0.01)
    np.testing.assert_allclose(mean[3:], V_INTENT, atol=2e-4)
    # The tool did it: the tip moved by the intended velocity over the last second.
    sim = result.simulations[0]
    frame = sim.task.command_frame()
    context = sim.model.plant.CreateDefaultContext()
    p = []
    for q in (log.q[late][0], log.q[-1]):
        sim.model.plant.SetPositions(context, q)
        p.append(sim.model.plant.GetFrameByName(frame.parent_frame).CalcPoseInWorld(context))
    span = log.t[-1] - log.t[late][0]
    np.testing.assert_allclose(
        (p[1].translation() - p[0].translation()) / span, V_INTENT, atol=2e-4
    )
    turned = (p[1].rotation() @ p[0].rotation().inverse()).ToAngleAxis()
    np.testing.assert_allclose(turned.angle() * turned.axis() / span, W_INTENT, atol=0.01)


@pytest.mark.parametrize("source", INPUT_SOURCES)
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_application_scenario_runs_with_every_input(name, source):
    scenario = LoadScenario(DIAGRAMS_DIR / f"{name}.yaml", trials=1)
    ticks = max(2, round(0.03 / scenario.control_period))
    scenario.duration = ticks * scenario.control_period
    log = RunScenario(scenario, input_source=source, progress=False).logs[0]
    assert log.ticks == ticks + 1
    assert np.all(np.isfinite(log.user_input)) and np.all(np.isfinite(log.q))
    assert np.all(log.input_valid == 1.0)
    assert not np.any(log.status[:, 0] == Status.INPUT_INVALID)


# --------------------------------------------------------------- closed-loop holds


def test_stale_lcm_master_holds_and_resumes():
    scenario = free_scenario()
    scenario.input.master.source = "lcm"
    scenario.input.master.lcm_url = "memq://"
    scenario.input.master.timeout = 0.05
    sim = BuildSimulation(scenario, input_source="master")
    master = sim.diagram.GetSubsystemByName("input")
    simulator = start(sim, scenario)
    channel = scenario.input.master.channel

    def publish_until(t_end):
        t = simulator.get_context().get_time()
        while t < t_end - 1e-9:
            X = RigidTransform(RotationMatrix.MakeZRotation(0.5 * t), [0.02 * t, 0.0, 0.0])
            master.lcm.Publish(channel, MakeMasterMessage(X, t).encode())
            t += 0.01
            simulator.AdvanceTo(t)

    publish_until(0.5)
    q_moving = joint_positions(sim, simulator)
    simulator.AdvanceTo(0.6)  # 100 ms without a message: stale after 50 ms
    during = []
    for t in np.arange(0.62, 0.8, 0.04):
        simulator.AdvanceTo(t)
        during.append(joint_positions(sim, simulator))
    publish_until(1.2)
    assert_holds_then_resumes(q_moving, during, joint_positions(sim, simulator))


def test_paused_joystick_holds_and_resumes():
    meshcat = Meshcat()
    scenario = free_scenario()
    sim = BuildSimulation(scenario, meshcat=meshcat, input_source="joystick")
    simulator = start(sim, scenario)

    def press_pause():
        button = scenario.input.joystick.pause_button
        for value in (1.0, 0.0):
            values = [0.0] * 17
            values[button] = value
            message = {
                "type": "gamepad",
                "name": "",
                "gamepad": {"index": 0, "button_values": values, "axes": [0.0] * 4},
            }
            meshcat._InjectWebsocketMessage(msgpack.packb(message))
            now = simulator.get_context().get_time()
            simulator.AdvanceTo(now + 2 * scenario.input.joystick.poll_period)

    simulator.AdvanceTo(0.5)
    q_moving = joint_positions(sim, simulator)
    press_pause()
    during = []
    for t in np.arange(0.6, 0.9, 0.05):
        simulator.AdvanceTo(t)
        during.append(joint_positions(sim, simulator))
    # The Meshcat button does the same as the gamepad's: resume with it.
    meshcat._InjectWebsocketMessage(msgpack.packb({"type": "button", "name": PAUSE_BUTTON}))
    simulator.AdvanceTo(1.2)
    assert_holds_then_resumes(q_moving, during, joint_positions(sim, simulator))


class Dropout(LeafSystem):
    """Passes a 6-vector through, NaN during [start, stop): a sensor cable pulled out."""

    def __init__(self, start, stop):
        super().__init__()
        self._start, self._stop = start, stop
        self._in = self.DeclareVectorInputPort("in", 6)
        self.DeclareVectorOutputPort("out", 6, self._Calc)

    def _Calc(self, context, output: BasicVector):
        t = context.get_time()
        out = np.full(6, np.nan) if self._start <= t < self._stop else self._in.Eval(context)
        output.SetFromVector(out)


def test_force_sensor_dropout_holds_and_resumes():
    """surgeon → hand → (cable) → ForceSensor → controller → robot, the cable out 0.6–0.9 s."""
    scenario = free_scenario()
    model = MakeControlModel(scenario)
    plant, n, h = model.plant, model.plant.num_positions(), scenario.control_period
    task = MakeTask(scenario.task, TaskContext(plant, model.q0, model.task_frames, None))
    f = scenario.input.force
    builder = DiagramBuilder()
    controller = builder.AddSystem(
        VirtualFixtureController(
            plant,
            phases=task.phases(),
            control_period=h,
            joint_limits=JointLimits.FromPlant(plant),
            command_frame=task.command_frame(),
        )
    )
    robot = builder.AddSystem(KinematicRobot(n))
    surgeon = builder.AddSystem(SimulatedSurgeon(task, plant, scenario.surgeon, seed=0))
    sensor_frame = TaskFrame("ft", f.sensor_frame)
    hand = builder.AddSystem(
        HandOnHandle(
            plant, task.command_frame(), sensor_frame, f.admittance_linear, f.admittance_angular
        )
    )
    cable = builder.AddSystem(Dropout(0.6, 0.9))
    sensor = builder.AddSystem(ForceSensor(plant, task.command_frame(), f, f.sample_period))
    state = robot.GetOutputPort("state")
    builder.Connect(controller.GetOutputPort("joint_state_command"), robot.get_input_port())
    for port in (controller, surgeon, hand, sensor):
        builder.Connect(state, port.GetInputPort("robot_state"))
    builder.Connect(surgeon.GetOutputPort("twist"), hand.GetInputPort("twist"))
    builder.Connect(hand.GetOutputPort("wrench"), cable.get_input_port())
    builder.Connect(cable.get_output_port(), sensor.GetInputPort("wrench"))
    builder.Connect(sensor.GetOutputPort("user_input"), controller.GetInputPort("user_input"))
    builder.Connect(
        sensor.GetOutputPort("user_input_valid"), controller.GetInputPort("user_input_valid")
    )
    status = LogVectorOutput(controller.GetOutputPort("status"), builder, publish_period=h)
    q_log = LogVectorOutput(state, builder, publish_period=h)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    controller.SetInitialCommand(controller.GetMyMutableContextFromRoot(context), model.q0)
    Simulator(diagram, context).AdvanceTo(1.5)

    t = status.FindLog(context).sample_times()
    codes = status.FindLog(context).data()[0]
    q = q_log.FindLog(context).data()[:n].T
    out = (t > 0.6 + 1.5 * h) & (t < 0.9)
    assert np.all(codes[out] == Status.INPUT_INVALID)
    assert np.all(codes[(t > 0.2) & (t < 0.6)] == Status.OK)
    assert np.all(codes[t > 0.9 + 1.5 * h] == Status.OK)
    held = q[out]
    np.testing.assert_array_equal(held, np.broadcast_to(held[0], held.shape))
    assert np.linalg.norm(q[t > 1.4][0] - held[0]) > 1e-4  # moving again
