"""RelaxButton: a Meshcat button that relaxes the fixtures, for sources without their own."""

import dataclasses

import msgpack
import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from vf_drake.diagram import BuildSimulation
from vf_drake.inputs.joystick import RELAX_BUTTON
from vf_drake.inputs.relax_button import POLL_PERIOD, RelaxButton
from vf_drake.safety import Status
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import StartContext


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def click(meshcat, times: int = 1):
    for _ in range(times):
        meshcat._InjectWebsocketMessage(msgpack.packb({"type": "button", "name": RELAX_BUTTON}))


def test_each_click_toggles_the_relax_from_the_next_poll(meshcat):
    button = RelaxButton(meshcat)
    simulator = Simulator(button)
    context = simulator.get_mutable_context()
    relax = button.GetOutputPort("relax")
    click(meshcat)  # before initialization: not counted
    simulator.Initialize()
    assert relax.Eval(context)[0] == 0.0
    states = []
    for clicks in (1, 0, 1, 2, 0):
        click(meshcat, clicks)
        simulator.AdvanceTo(context.get_time() + POLL_PERIOD)
        states.append(relax.Eval(context)[0])
    # Two clicks within one poll toggle twice: a double click leaves the state as it was.
    assert states == [1.0, 1.0, 0.0, 0.0, 0.0]


def test_a_hold_the_robot_cannot_clear_ends_with_a_click(meshcat):
    """The serial arm without gravity compensation on soft gains sags off the pivot and
    holds (FIXTURE_LOST) for good under the servo's static sag; with a force sensor there had
    been no relax action to get out. Meshcat's button relaxes the fixtures: the tick moves."""
    scenario = LoadScenario("diagrams/virtual_rcm_serial_arm.yaml")
    assert scenario.input.source != "joystick"
    soft = dataclasses.replace(scenario.plant.pd, revolute_kp=2.0e3, revolute_kd=100.0)
    scenario.plant = dataclasses.replace(scenario.plant, pd=soft, gravity_compensation=False)
    sim = BuildSimulation(scenario, meshcat=meshcat, seed=0)
    context = StartContext(sim, seed=0)
    controller_context = sim.controller.GetMyMutableContextFromRoot(context)
    simulator = Simulator(sim.diagram, context)
    simulator.Initialize()
    status = sim.controller.GetOutputPort("status")
    command = sim.controller.GetOutputPort("joint_position_command")
    simulator.AdvanceTo(0.6)
    assert status.Eval(controller_context)[0] == Status.FIXTURE_LOST
    held = command.Eval(controller_context).copy()
    simulator.AdvanceTo(0.7)
    assert status.Eval(controller_context)[0] == Status.FIXTURE_LOST
    np.testing.assert_array_equal(command.Eval(controller_context), held)
    click(meshcat)
    simulator.AdvanceTo(0.75)
    assert status.Eval(controller_context)[0] == Status.RELAXED  # a tick that moves
    assert np.max(np.abs(command.Eval(controller_context) - held)) > 1e-4  # rad: it moves


def test_clicks_after_the_button_is_added_again_count_from_its_reset(meshcat):
    """``AddButton`` of an existing name resets its count (a second Diagram on one Meshcat):
    the count went below the one last read, and two clicks after it had toggled once."""
    button = RelaxButton(meshcat)
    simulator = Simulator(button)
    context = simulator.get_mutable_context()
    relax = button.GetOutputPort("relax")
    simulator.Initialize()
    for _ in range(3):  # on, off, on
        click(meshcat)
        simulator.AdvanceTo(context.get_time() + POLL_PERIOD)
    assert relax.Eval(context)[0] == 1.0
    meshcat.AddButton(RELAX_BUTTON)  # its count back to 0
    click(meshcat, 2)
    simulator.AdvanceTo(context.get_time() + POLL_PERIOD)
    assert relax.Eval(context)[0] == 1.0  # two clicks: as it was
    click(meshcat)
    simulator.AdvanceTo(context.get_time() + POLL_PERIOD)
    assert relax.Eval(context)[0] == 0.0
