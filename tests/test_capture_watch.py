"""CaptureWatch: FIXTURE_LOST once a fixture that was within its capture is found beyond it."""

import math

import numpy as np
import pytest

from vf_drake import StayOnPoint
from vf_drake.capture_watch import CaptureWatch
from vf_drake.fixtures.follow_input import FollowInput
from vf_drake.safety import Status

TOLERANCE, CAPTURE = 1e-4, 2e-3  # m
INSIDE, BEYOND = 1e-3, 3e-3  # errors (m): within the capture, and beyond it


@pytest.fixture
def watch_and_flags(tip):
    pivot = StayOnPoint("pivot", tip, [0, 0, 0], tolerance=TOLERANCE, capture_distance=CAPTURE)
    free = FollowInput("free", tip)
    watch = CaptureWatch([free, pivot], num_joints=3, num_phases=2)
    return watch, watch.initial_flags()


def _errors(pivot_error):
    return np.array([0.0, pivot_error])


def _sent_within():
    """Where the last command sent the robot: on the pivot (the robot did not follow)."""
    return _errors(0.0)


def _check(watch, flags, error, phase=0, relaxed=False, sent=_sent_within):
    return watch.Check(_errors(error), flags, phase, relaxed, sent)


def test_a_fixture_found_beyond_its_capture_after_being_within_it_is_lost(watch_and_flags):
    watch, flags = watch_and_flags
    assert _check(watch, flags, INSIDE) is None
    report = _check(watch, flags, BEYOND)
    assert report.status is Status.FIXTURE_LOST and not report.moves
    assert report.fixtures == ("pivot",)
    assert report.message.startswith(
        "the robot is 2.9 mm outside fixture 'pivot' (tolerance 0.1 mm), beyond its capture "
        "distance (2 mm), after it had been within it"
    )
    assert np.all(report.dq == 0.0)
    assert _check(watch, flags, BEYOND) is not None  # until it is back
    assert _check(watch, flags, INSIDE) is None


def test_a_fixture_that_starts_beyond_its_capture_is_one_the_user_brings_in(watch_and_flags):
    watch, flags = watch_and_flags
    for error in (BEYOND, 2 * BEYOND, BEYOND, INSIDE):
        assert _check(watch, flags, error) is None
    assert _check(watch, flags, BEYOND) is not None  # now captured, then left


def test_relaxing_takes_a_fixture_out_of_the_capture_without_a_hold(watch_and_flags):
    watch, flags = watch_and_flags
    _check(watch, flags, INSIDE)
    assert _check(watch, flags, BEYOND, relaxed=True) is None
    assert _check(watch, flags, BEYOND) is None  # released beyond: not lost


def test_a_new_phase_and_an_unmeasured_tick_keep_apart(watch_and_flags):
    watch, flags = watch_and_flags
    _check(watch, flags, INSIDE)
    assert _check(watch, flags, math.nan) is None  # a hold's NaN errors …
    assert _check(watch, flags, BEYOND) is not None  # … forget nothing
    _check(watch, flags, INSIDE)
    assert _check(watch, flags, BEYOND, phase=1) is None  # another phase starts afresh


def test_a_fixture_with_an_infinite_capture_is_never_lost(tip):
    pivot = StayOnPoint("pivot", tip, [0, 0, 0], tolerance=TOLERANCE, capture_distance=math.inf)
    watch = CaptureWatch([pivot], num_joints=3, num_phases=1)
    flags = watch.initial_flags()
    watch.Check(np.array([INSIDE]), flags, 0, False, lambda: np.array([0.0]))
    assert watch.Check(np.array([1.0]), flags, 0, False, lambda: np.array([0.0])) is None


def test_a_command_that_left_the_capture_itself_is_no_robot_fault(watch_and_flags):
    """At a long period a step's second-order term may carry the command out of the capture:
    the robot went where it was sent, so the fixture is one the user brings in."""
    watch, flags = watch_and_flags
    _check(watch, flags, INSIDE)
    asked = []

    def sent_beyond():
        asked.append(True)
        return _errors(BEYOND)

    assert _check(watch, flags, BEYOND, sent=sent_beyond) is None
    assert _check(watch, flags, 2 * BEYOND, sent=sent_beyond) is None
    assert asked == [True]  # asked once, when the fixture first left


@pytest.mark.parametrize("phase", [-1, 2, 7])
def test_a_tick_without_a_phase_keeps_the_flags(watch_and_flags, phase):
    """A sequencer's non-finite phase (−1: the tick holds) had reset every flag, releasing a
    lost fixture as one the user brings in; and so had one past the last phase (a one-tick
    glitch of phase 1 on a one-phase task let a sagging arm go 140 mm off, every tick OK)."""
    watch, flags = watch_and_flags
    _check(watch, flags, INSIDE)
    assert _check(watch, flags, BEYOND) is not None
    assert _check(watch, flags, BEYOND, phase=phase) is None
    assert _check(watch, flags, BEYOND) is not None  # still lost
