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


def test_stepping_from_the_command_a_reading_that_crept_off_in_a_hold_holds_until_it_is_back():
    """While the input is invalid the robot stays where it was sent, but the tool roll's
    reading creeps away at 2 rate-limited steps a tick (under the jump check's 3). On resume
    the step's start had gone to within resync_steps of that reading at once: the command
    moved 37 steps in one tick, every tick OK. A reading farther than resync_steps and a step
    from the command now holds where the robot was sent, until it is back."""
    arm = ControllerAlone(TROCAR, step_from="command")
    sent = arm.Start(STEER)
    roll = len(sent) - 1
    codes = []
    for k in range(1, 71):
        held = 10 <= k < 30
        drift = 2 * arm.step[roll] * (min(k, 30) - 9 if k >= 10 else 0)
        if k >= 50:
            drift = 0.0  # the encoder reads true again
        reading = sent.copy()
        reading[roll] += drift  # the robot is where it was sent; its reading is not
        command, code, report = arm.Tick(reading, user_input_valid=0.0 if held else 1.0)
        if code == Status.STATE_JUMP:
            assert "['joint_7']" in report.message, report.message
        assert np.max(np.abs(command - sent) / arm.step) <= 1.0 + 1e-9  # one step a tick
        codes.append(code)
        sent = command
    # Holding from the tick the reading passed 3 + 1 steps until it came back, then moving.
    assert codes[10] == Status.INPUT_INVALID and codes[11] == Status.STATE_JUMP
    assert set(codes[11:49]) == {Status.STATE_JUMP}
    assert set(codes[49:]) == {Status.OK}


@pytest.mark.parametrize("speed", [0.03, 0.1])
def test_stepping_from_the_command_a_robot_20_ms_behind_moves_on_through_a_reversal(speed):
    """The arm reads its commands 20 ticks late, the tip steered sideways at up to the input's
    0.1 m/s and back. Such a robot lies on the path it was sent: a first version of the hold
    for readings off the command held it on 278 of 600 ticks at 0.1 m/s, and on reversing."""
    arm = ControllerAlone(TROCAR, step_from="command")
    sent = [arm.Start([0, 0, 0, 0, speed, 0])] * 21
    codes = []
    for k in range(600):
        user = [0, 0, 0, 0, speed if k < 300 else -speed, 0]  # and back
        command, code, report = arm.Tick(sent[-21], user_input=user)
        assert np.max(np.abs(command - sent[-1]) / arm.step) <= 3.0 + 1e-9  # steps a tick
        codes.append(code)
        sent.append(command)
    assert set(codes) == {Status.OK}, report.message


def test_stepping_from_the_command_a_servo_of_40_ms_moves_on_through_a_reversal():
    """The arm behind a critically damped servo (time constant 40 ms, every joint), steered at
    0.1 m/s and back: its reading cuts the path's corner, and stays near it."""
    arm = ControllerAlone(TROCAR, step_from="command")
    x = arm.Start([0, 0, 0, 0, 0.1, 0])
    v = np.zeros_like(x)
    w, h = 1.0 / 0.04, arm.period
    codes = []
    for k in range(600):
        user = [0, 0, 0, 0, 0.1 if k < 300 else -0.1, 0]
        command, code, report = arm.Tick(x, user_input=user)
        codes.append(code)
        v = v + h * (w * w * (command - x) - 2 * w * v)
        x = x + h * v
    assert set(codes) == {Status.OK}, report.message


def test_with_the_jump_check_off_a_reading_that_crept_in_a_hold_still_holds():
    """``safety.max_joint_jump_factor: 0`` (for encoder noise) had turned the hold for a
    reading off the robot's path off too: the command moved 37 steps in one tick."""
    from vf_drake.safety import SafetyLimits

    arm = ControllerAlone(
        TROCAR, step_from="command", safety=SafetyLimits(max_joint_jump_factor=0.0)
    )
    sent = arm.Start(STEER)
    roll = len(sent) - 1
    worst = 0.0
    codes = []
    for k in range(1, 41):
        held = 10 <= k < 30
        drift = 2 * arm.step[roll] * (min(k, 30) - 9 if k >= 10 else 0)
        reading = sent.copy()
        reading[roll] += drift
        command, code, _ = arm.Tick(reading, user_input_valid=0.0 if held else 1.0)
        worst = max(worst, float(np.max(np.abs(command - sent) / arm.step)))
        codes.append(code)
        sent = command
    assert worst <= 1.0 + 1e-9
    assert set(codes[30:]) == {Status.STATE_JUMP}


def test_stepping_from_the_command_a_reading_offset_from_the_robot_never_leads_it_away():
    """An encoder offset on the tool roll, grown to 10 rate-limited steps: the reading stays that
    far from where the robot is sent. Rejoined a step a tick, the command had followed it away at
    full speed (300 steps in 0.3 s, every tick OK); rejoined at once, it had jumped several
    steps and then held. It now holds where it was sent, and says why."""
    arm = ControllerAlone(TROCAR, step_from="command")
    start = arm.Start([0] * 6)
    roll = len(start) - 1
    sent = start
    for k in range(300):
        reading = sent.copy()
        reading[roll] += 2 * min(k, 5) * arm.step[roll]  # under the jump check's 3 a tick
        sent, code, report = arm.Tick(reading)
        assert code == (Status.OK if k < 3 else Status.STATE_JUMP), report.message
    # At most the one step a start within resync_steps of the reading took before it strayed.
    assert np.max(np.abs(sent - start) / arm.step) <= 1.0 + 1e-9
    (first,) = arm.controller.first_reports(arm.context)
    assert first["message"].startswith(
        "the reading of ['joint_7'] is farther from where the robot was sent, and from its path "
        "over the last 50 ms, than resync_steps allow (joint_7 "
    ), first["message"]
    assert "has not come back to where the robot was sent since it strayed" in report.message


def test_a_relaxed_tick_says_so():
    arm = ControllerAlone(TROCAR)
    sent = arm.Start(STEER, relax=1.0)
    _, code, report = arm.Tick(sent)
    assert code == Status.RELAXED
    assert report.message.startswith("the user relaxes the fixtures: tolerances × 10 ")


def test_stepping_from_the_command_relaxing_releases_a_lost_fixture():
    """The arm's reading lags 2.9 steps of joint 1 behind its commands (within resync_steps):
    the port 2.37 mm off, beyond its capture, and held as lost. Relaxing releases it, as
    stepping from the reading does; the watch had re-captured it from the command's errors
    (on the port) while relaxed, and lost it again 7 ticks after the release."""
    arm = ControllerAlone(TROCAR, step_from="command")
    sent = arm.Start([0] * 6, relax=0.0)

    def run(ticks, lag_steps, relax):
        nonlocal sent
        codes = []
        for _ in range(ticks):
            reading = sent.copy()
            reading[0] += lag_steps * arm.step[0]
            sent, code, _ = arm.Tick(reading, relax=relax)
            codes.append(code)
        return codes

    assert set(run(10, 0.0, 0.0)) == {Status.OK}
    assert run(30, 2.9, 0.0)[-1] == Status.FIXTURE_LOST
    assert set(run(30, 2.9, 1.0)) == {Status.RELAXED}
    # Released beyond its capture: a fixture the user brings in, as at the start.
    assert set(run(40, 2.9, 0.0)) == {Status.OK}


def test_where_the_step_starts_is_fixed_at_construction():
    """Stepping from the command keeps the positions sent (the check of a reading off the
    robot's path), declared when the controller is built: switching the attribute afterwards
    would have stepped from the command without it."""
    arm = ControllerAlone(TROCAR)
    assert arm.controller.step_from == "measured"
    with pytest.raises(AttributeError):
        arm.controller.step_from = "command"
