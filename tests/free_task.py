"""The free-following task (the tool follows the input under no fixture) and a started run."""

import numpy as np
from pydrake.systems.analysis import Simulator

from vf_drake.simulation import StartContext

from scenario_tasks import STEADY_HAND_TOOL_TIP, checked_scenario

V_INTENT = np.array([0.003, -0.002, 0.001])
W_INTENT = np.array([0.0, 0.0, 0.2])

# The tool tip follows the input freely; the hand has no aim error, wobble or drift, so its
# deliberate twist is exactly the intent (tremor stays on).
FREE_TASK = (
    STEADY_HAND_TOOL_TIP
    + f"""name: free
task: !FixtureListTask
  fixtures:
    - {{type: FollowInput, name: follow, frame: tool_tip}}
  velocity: {V_INTENT.tolist()}
  angular_velocity: {W_INTENT.tolist()}
surgeon: {{aim_error: 0.0, wobble: 0.0, drift_speed: 0.0}}
duration: 1.6
"""
)


def free_scenario():
    scenario = checked_scenario(FREE_TASK)
    return scenario


def start(sim, scenario, seed=0):
    """A Simulator of a built simulation, initialised as RunScenario does."""
    simulator = Simulator(sim.diagram, StartContext(sim, seed))
    simulator.Initialize()
    return simulator


def joint_positions(sim, simulator):
    robot = sim.diagram.GetSubsystemByName("robot")
    state = robot.GetOutputPort("state").Eval(robot.GetMyContextFromRoot(simulator.get_context()))
    return state[: sim.model.plant.num_positions()].copy()


def assert_holds_then_resumes(q_before_hold, q_during, q_after):
    """q_during: positions sampled while invalid; they do not change. Then it moves again."""
    for q in q_during[1:]:
        np.testing.assert_array_equal(q, q_during[0])
    assert np.linalg.norm(q_during[0] - q_before_hold) > 1e-6, "it was moving before"
    assert np.linalg.norm(q_after - q_during[-1]) > 1e-6, "it moves again"
