"""The small systems around the simulated robot: the kinematic robot, the servo feedforward."""

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import JointIndex
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.diagram import BuildSimulation, MakeControlModel
from vf_drake.robot_systems import (
    AddServoFeedforward,
    KinematicRobot,
    WarnIfNoiseDrifts,
    WarnIfServoRings,
)
from vf_drake.scenario import LoadScenario
from vf_drake.scene import AddScene
from vf_drake.simulation import RunScenario


def test_the_kinematic_robot_passes_its_command_through_with_named_ports():
    command = np.arange(6.0) - 2.5
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(command))
    robot = builder.AddSystem(KinematicRobot(3))
    builder.Connect(source.get_output_port(), robot.GetInputPort("joint_state_command"))
    diagram = builder.Build()
    state = robot.GetOutputPort("state")
    assert robot.get_input_port().size() == state.size() == 6
    assert robot.HasDirectFeedthrough(0, 0)
    np.testing.assert_array_equal(
        state.Eval(robot.GetMyContextFromRoot(diagram.CreateDefaultContext())), command
    )


def _damping(plant) -> np.ndarray:
    D = np.zeros(plant.num_velocities())
    for i in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(i))
        if joint.num_velocities():
            D[joint.velocity_start()] = joint.default_damping_vector()[0]
    return D


@pytest.mark.parametrize("gravity", [True, False])
@pytest.mark.parametrize("scenario", ["virtual_rcm", "path_following_serial_arm"])
def test_the_feedforward_cancels_gravity_and_damping(scenario, gravity):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 1e-3)
    AddScene(plant, LoadScenario(DIAGRAMS_DIR / f"{scenario}.yaml"))
    n = plant.num_positions()
    rng = np.random.default_rng(2)
    state = np.concatenate((0.3 * rng.standard_normal(n), rng.standard_normal(n)))
    desired = np.concatenate((0.3 * rng.standard_normal(n), rng.standard_normal(n)))
    state_source = builder.AddSystem(ConstantVectorSource(state))
    desired_source = builder.AddSystem(ConstantVectorSource(desired))
    out = AddServoFeedforward(
        builder,
        plant,
        state_source.get_output_port(),
        desired_source.get_output_port(),
        gravity=gravity,
    )
    diagram = builder.Build()
    u = out.Eval(out.get_system().GetMyContextFromRoot(diagram.CreateDefaultContext()))

    # u = B⁺ (−τ_g(q) + D v_d), computed here from the plant directly.
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, state[:n])
    tau = _damping(plant) * desired[n:]
    if gravity:
        tau = tau - plant.CalcGravityGeneralizedForces(context)
    B_pinv = plant.MakeActuationMatrixPseudoinverse().toarray()
    np.testing.assert_allclose(u, B_pinv @ tau, rtol=1e-12, atol=1e-12)
    assert np.any(_damping(plant) > 0)  # the damping term is exercised
    if gravity:
        assert np.linalg.norm(plant.CalcGravityGeneralizedForces(context)) > 0.1


def test_encoder_noise_that_fixtures_would_drift_with_is_warned_of(caplog):
    """Stepping from noisy readings puts their noise in every command: on the kinematic serial
    arm, 1e-4 rad had walked the trocar's port 2.3 mm out of its 0.1 mm, every tick OK."""
    scenario = LoadScenario(DIAGRAMS_DIR / "trocar.yaml", settings=["plant.mode=kinematic"])
    sim = BuildSimulation(scenario)
    problem, q0, h = sim.controller.problem, sim.model.q0, scenario.control_period
    said = WarnIfNoiseDrifts(problem, q0, 1e-4, h)
    assert len(said) == 1 and said[0].startswith("noise.encoder: 0.0001 on the readings moves")
    assert "fixture 'port''s frame about 0.1" in said[0] and "plant.step_from: command" in said[0]
    assert said[0] in caplog.text
    assert WarnIfNoiseDrifts(problem, q0, 1e-5, h) == []  # 1e-5 stays within the tolerance


@pytest.mark.parametrize("path", sorted(DIAGRAMS_DIR.glob("*.yaml")), ids=lambda p: p.stem)
def test_the_shipped_servo_gains_are_damped(path):
    scenario = LoadScenario(path)
    model = MakeControlModel(scenario)
    assert WarnIfServoRings(model.plant, model.q0, scenario.plant.pd) == []


def test_a_ringing_servo_is_warned_of_with_the_gain_that_damps_it(caplog):
    """revolute_kd 1e-3 on the trocar's arm had carried its port 0.34 mm beyond its 0.1 mm."""
    scenario = LoadScenario(DIAGRAMS_DIR / "trocar.yaml", settings=["plant.pd.revolute_kd=1e-3"])
    model = MakeControlModel(scenario)
    said = WarnIfServoRings(model.plant, model.q0, scenario.plant.pd)
    assert len(said) == 1 and said[0].startswith(
        "plant.pd: revolute_kd 0.001 with revolute_kp 200000 leaves the servo underdamped: its "
        "least damped mode has a damping ratio of 0.00035, and the modes below 0.3 move "
        "'joint_1', 'joint_2', 'joint_3', 'joint_4', 'joint_5', 'joint_6', 'joint_7' most"
    )
    # The k_d it names (rounded up) damps every mode; 1 % less does not.
    least = float(said[0].rsplit("revolute_kd ≥ ", 1)[1].split()[0])
    for kd, warned in ((least, False), (0.99 * least, True)):
        settings = [f"plant.pd.revolute_kd={kd}"]
        damped = LoadScenario(DIAGRAMS_DIR / "trocar.yaml", settings=settings)
        assert bool(WarnIfServoRings(model.plant, model.q0, damped.plant.pd)) == warned, kd
    # A dynamic run says so once, at its start.
    caplog.clear()
    scenario.duration = 0.01
    RunScenario(scenario, progress=False)
    assert caplog.text.count("leaves the servo underdamped") == 1
