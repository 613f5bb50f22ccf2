"""Scenario helpers for the task tests: a task on its controller plant, a brief trial's log."""

import dataclasses

import numpy as np

from vf_drake.diagram import MakeControlModel
from vf_drake.scenario import CheckScenario, LoadScenario, LoadScenarioText
from vf_drake.simulation import Kinematics, RunScenario
from vf_drake.tasks import MakeTask, TaskContext

#: The head of a scenario file: the Steady Hand with the straight tool, one task frame at its tip.
STEADY_HAND_TOOL_TIP = """
robot: {model: package://vf_drake/steady_hand/steady_hand.sdf}
tool: {model: package://vf_drake/tools/straight_tool.sdf, body: tool}
task_frames:
  - {name: tool_tip, frame: tool_tip}
"""


#: The tool tip's speed along the line of :func:`line_on_lcm` (m/s).
LINE_SPEED = 0.004


def line_on_lcm(*, duration: float, first_state_timeout: float, lcm_url: str = "memq://") -> str:
    """A scenario file's text: the tip pushed along a line at :data:`LINE_SPEED` by the
    scripted hand, the Steady Hand a robot over LCM (in memory by default)."""
    return (
        STEADY_HAND_TOOL_TIP
        + f"""name: on_lcm
task: !FixtureListTask
  fixtures:
    - {{type: MoveAlongLine, name: line, frame: tool_tip, direction: [1, 0, 0]}}
  velocity: [{LINE_SPEED}, 0.0, 0.0]
input: {{source: script}}
plant: {{mode: lcm, lcm_url: "{lcm_url}", first_state_timeout: {first_state_timeout}}}
duration: {duration}
"""
    )


def checked_scenario(text: str, **plant):
    """The scenario of YAML ``text``, with ``plant`` fields overridden, checked as a file's is."""
    scenario = LoadScenarioText(text)
    for name, value in plant.items():
        setattr(scenario.plant, name, value)
    CheckScenario(scenario)
    return scenario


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


class ControllerAlone:
    """A scenario's VirtualFixtureController in a Simulator of its own, its inputs fixed by
    hand each tick: a robot that reads what the test says.

    Args:
        path: The scenario file.
        **controller: Further VirtualFixtureController arguments (``step_from``, ...).
    """

    def __init__(self, path, **controller):
        from pydrake.systems.analysis import Simulator

        from vf_drake.controller import VirtualFixtureController
        from vf_drake.diagram import ControlJointLimits

        scenario = LoadScenario(path)
        model = MakeControlModel(scenario)
        task = MakeTask(
            scenario.task,
            TaskContext(model.plant, model.q0, model.task_frames, scenario.surgeon, model.diagram),
        )
        self.controller = VirtualFixtureController(
            model.plant,
            phases=task.phases(),
            control_period=scenario.control_period,
            joint_limits=ControlJointLimits(scenario, model.plant),
            command_frame=task.command_frame(),
            diagram=model.diagram,
            **controller,
        )
        self.q0 = np.asarray(model.q0, dtype=float)
        self.period = scenario.control_period
        #: One rate-limited step of each joint (rad or m), shape (n,).
        self.step = self.controller.problem.joint_limits.rate * self.period
        self.simulator = Simulator(self.controller)
        self.context = self.simulator.get_mutable_context()
        self.ticks = 0

    def Start(self, user_input, **ports) -> np.ndarray:
        """Fixes the robot at q0, the user input and ``ports`` (name: value); initializes.
        Returns the first command."""
        self.Fix(robot_state=np.r_[self.q0, np.zeros(len(self.q0))], user_input=user_input)
        self.Fix(**ports)
        self.simulator.Initialize()
        return self.Command()

    def Fix(self, **ports) -> None:
        """Fixes each input port ``name`` to ``value`` (a number or a vector)."""
        for name, value in ports.items():
            port = self.controller.GetInputPort(name)
            port.FixValue(self.context, np.atleast_1d(np.asarray(value, dtype=float)))

    def Tick(self, q=None, **ports):
        """One tick with the robot reading ``q`` (if given) and ``ports`` fixed; returns (the
        command, the status code, the status report)."""
        if q is not None:
            ports["robot_state"] = np.r_[q, np.zeros(len(q))]
        self.Fix(**ports)
        self.ticks += 1
        self.simulator.AdvanceTo(self.ticks * self.period)
        code = int(self.controller.GetOutputPort("status").Eval(self.context)[0])
        report = self.controller.GetOutputPort("status_report").Eval(self.context)
        return self.Command(), code, report

    def Command(self) -> np.ndarray:
        return self.controller.GetOutputPort("joint_position_command").Eval(self.context).copy()
