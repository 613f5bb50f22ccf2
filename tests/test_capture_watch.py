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
    watch = CaptureWatch([free, pivot], num_joints=3)
    return watch, watch.initial_flags()


def _errors(pivot_error):
    return np.array([0.0, pivot_error])


def test_a_fixture_found_beyond_its_capture_after_being_within_it_is_lost(watch_and_flags):
    watch, flags = watch_and_flags
    assert watch.Check(_errors(INSIDE), flags, 0, False) is None
    report = watch.Check(_errors(BEYOND), flags, 0, False)
    assert report.status is Status.FIXTURE_LOST and not report.moves
    assert report.fixtures == ("pivot",)
    assert report.message.startswith(
        "the robot is 2.9 mm outside fixture 'pivot' (tolerance 0.1 mm), beyond its capture "
        "distance (2 mm), after it had been within it"
    )
    assert np.all(report.dq == 0.0)
    assert watch.Check(_errors(BEYOND), flags, 0, False) is not None  # until it is back
    assert watch.Check(_errors(INSIDE), flags, 0, False) is None


def test_a_fixture_that_starts_beyond_its_capture_is_one_the_user_brings_in(watch_and_flags):
    watch, flags = watch_and_flags
    for error in (BEYOND, 2 * BEYOND, BEYOND, INSIDE):
        assert watch.Check(_errors(error), flags, 0, False) is None
    assert watch.Check(_errors(BEYOND), flags, 0, False) is not None  # now captured, then left


def test_relaxing_takes_a_fixture_out_of_the_capture_without_a_hold(watch_and_flags):
    watch, flags = watch_and_flags
    watch.Check(_errors(INSIDE), flags, 0, False)
    assert watch.Check(_errors(BEYOND), flags, 0, True) is None
    assert watch.Check(_errors(BEYOND), flags, 0, False) is None  # released beyond: not lost


def test_a_new_phase_and_an_unmeasured_tick_keep_apart(watch_and_flags):
    watch, flags = watch_and_flags
    watch.Check(_errors(INSIDE), flags, 0, False)
    assert watch.Check(_errors(math.nan), flags, 0, False) is None  # a hold's NaN errors …
    assert watch.Check(_errors(BEYOND), flags, 0, False) is not None  # … forget nothing
    watch.Check(_errors(INSIDE), flags, 0, False)
    assert watch.Check(_errors(BEYOND), flags, 1, False) is None  # another phase starts afresh


def test_a_fixture_with_an_infinite_capture_is_never_lost(tip):
    pivot = StayOnPoint("pivot", tip, [0, 0, 0], tolerance=TOLERANCE, capture_distance=math.inf)
    watch = CaptureWatch([pivot], num_joints=3)
    flags = watch.initial_flags()
    watch.Check(np.array([INSIDE]), flags, 0, False)
    assert watch.Check(np.array([1.0]), flags, 0, False) is None
