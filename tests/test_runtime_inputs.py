"""Bad values on the controller's input ports at run time: a hold where the robot was sent, a
message that quotes the value, and never a command that leaps (a run-time fuzz's findings)."""

import math

import numpy as np
import pytest

from vf_drake.safety import Status

from scenario_tasks import ControllerAlone

TROCAR = "diagrams/trocar.yaml"
STEER = [0, 0, 0, 0, 0.03, 0]  # the tip steered sideways at 30 mm/s


@pytest.mark.parametrize("step_from", ["measured", "command"])
def test_a_reading_whose_sum_overflows_holds_where_the_robot_was_sent(step_from):
    """Two joints read 1e308: each finite, their sum not. The hold had latched that reading
    as the command (1e308 rad, for good: no later reading agreed with it)."""
    arm = ControllerAlone(TROCAR, step_from=step_from)
    sent = arm.Start(STEER)
    for _ in range(2):
        sent, code, _ = arm.Tick(sent)
        assert code == Status.OK
    bad = sent.copy()
    bad[:2] = 1e308
    command, code, report = arm.Tick(bad)
    assert code == Status.STATE_OUT_OF_RANGE, report.message
    assert "reads 1e+308" in report.message
    np.testing.assert_array_equal(command, sent)
    command, code, _ = arm.Tick(sent)  # the reading is the robot's again
    assert code == Status.OK
    assert 0 < np.max(np.abs(command - sent) / arm.step) <= 1.0 + 1e-9


@pytest.mark.parametrize("phase", [0.5, 1.4999, -0.4, 1.0, 1e300, math.nan])
def test_a_phase_input_that_names_no_phase_holds_and_quotes_it(phase):
    """The phase was rounded: 0.5 and 1.4999 ran phase 0 and 1 with every tick OK, and 1e300
    was quoted as a 300-digit integer. The trocar task has one phase, 0."""
    arm = ControllerAlone(TROCAR)
    sent = arm.Start(STEER, phase=0.0)
    sent, code, _ = arm.Tick(sent)
    assert code == Status.OK
    command, code, report = arm.Tick(sent, phase=phase)
    assert code == Status.INPUT_INVALID
    np.testing.assert_array_equal(command, sent)
    assert report.message == (
        f"the phase input is {phase:.6g}, not one of the task's phases (0 to 0, an integer)"
    )
    _, code, _ = arm.Tick(sent, phase=0.0)
    assert code == Status.OK


def test_stepping_from_the_command_a_reading_that_crept_off_in_a_hold_is_rejoined_a_step_a_tick():
    """While the input is invalid the robot stays where it was sent, but the tool roll's
    reading creeps away at 2 rate-limited steps a tick (under the jump check's 3). On resume
    the step's start had gone to within resync_steps of that reading at once: the command
    moved 37 steps in one tick, every tick OK. It now moves a step a tick toward it, the
    step's own on top."""
    arm = ControllerAlone(TROCAR, step_from="command")
    sent = arm.Start(STEER)
    roll = len(sent) - 1
    drift = 0.0
    worst = 0.0
    for k in range(1, 61):
        held = 10 <= k < 30
        if held:
            drift += 2 * arm.step[roll]
        reading = sent.copy()
        reading[roll] += drift  # the robot is where it was sent; its reading is not
        command, code, report = arm.Tick(reading, user_input_valid=0.0 if held else 1.0)
        assert code == (Status.INPUT_INVALID if held else Status.OK), report.message
        worst = max(worst, float(np.max(np.abs(command - sent) / arm.step)))
        sent = command
    assert worst <= 2.0 + 1e-9  # steps a tick: one to rejoin, one of the step itself


def test_a_relaxed_tick_says_so():
    arm = ControllerAlone(TROCAR)
    sent = arm.Start(STEER, relax=1.0)
    _, code, report = arm.Tick(sent)
    assert code == Status.RELAXED
    assert report.message.startswith("the user relaxes the fixtures: tolerances × 10 ")
