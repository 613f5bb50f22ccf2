"""Scenario helpers for the task tests: a task on its controller plant, a brief trial's log."""

import dataclasses

import numpy as np

from vf_drake.diagram import MakeControlModel
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import Kinematics, RunScenario
from vf_drake.tasks import MakeTask, TaskContext

#: The head of a scenario file: the Steady Hand with the straight tool, one task frame at its tip.
STEADY_HAND_TOOL_TIP = """
robot: {model: package://vf_drake/steady_hand/steady_hand.sdf}
tool: {model: package://vf_drake/tools/straight_tool.sdf, body: tool}
task_frames:
  - {name: tool_tip, frame: tool_tip}
"""


def build_task(scenario):
    """Returns (task, control model): the scenario's task on its controller plant."""
    model = MakeControlModel(scenario)  # what BuildSimulation does first
    context = TaskContext(model.plant, model.q0, model.task_frames, scenario.surgeon)
    return MakeTask(scenario.task, context), model


def brief_trial(path):
    """Returns (task, Kinematics, log, q0) of one 0.01 s trial of the scenario file ``path``."""
    result = RunScenario(LoadScenario(path, duration=0.01), trials=1, progress=False)
    simulation = result.simulations[0]
    kinematics = Kinematics(simulation.model.plant)
    return simulation.task, kinematics, result.logs[0], simulation.model.q0


def held_still(log, q):
    """Returns ``log`` with the robot held at ``q`` (n,): its q is ``q`` on every tick."""
    return dataclasses.replace(log, q=np.tile(q, (log.ticks, 1)))
