"""The metrics' own arithmetic: why a run held, and a fixture beyond its tolerance or
approaching it."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from vf_drake import StayOnPoint, TaskFrame
from vf_drake.metrics import FormatMetrics, _BeyondTolerance, _Excess, _FirstReports

SLACK = 1e-6  # the solver's accepted slack (safety.bound_tolerance)
POINT = StayOnPoint("point", TaskFrame("tip", "tool_tip"), [0.0, 0.0, 0.0], tolerance=1e-4)
NAN = math.nan


def _summary(**fields) -> dict:
    """A metrics dict with nothing to report but ``fields``, for FormatMetrics."""
    base = {
        "scenario": "s",
        "tick_time_us": {"median": 1.0, "p99": 2.0},
        "status_counts": {},
        "errors": {},
        "values": {},
    }
    return {**base, **fields}


def test_a_fixture_that_takes_over_outside_and_approaches_is_recovering_not_beyond():
    # Active from the second row, 0.5 mm off and closing in; then in; then pushed out, twice.
    errors = np.array([NAN, 6e-4, 4e-4, 2e-4, 1e-4, 0.0, 3e-4, 2e-4, 0.0, NAN, 5e-4, 7e-4])
    beyond, recovering = _Excess(POINT, errors, SLACK)
    # The first stretch starts 0.5 mm out (excess 0.5 − 0.1 mm) and only shrinks until it is
    # within: recovering. Once within, leaving again is beyond. A new stretch (after NaN:
    # another phase) that grows before it gets within is beyond from its start.
    np.testing.assert_allclose(recovering, [5e-4, 3e-4, 1e-4])
    np.testing.assert_allclose(beyond, [2e-4, 1e-4, 4e-4, 6e-4])


@pytest.mark.parametrize(
    "errors",
    [
        [5e-4, 5e-4, 5e-4, 5e-4],  # held outside (bounds in conflict, a hold): no approach
        [9e-4, 7e-4, 5e-4, 3e-4],  # approaching, but the log ends before it is within
        [9e-4, 7e-4, NAN, 0.0],  # approaching, but its phase ends before it is within
    ],
)
def test_a_fixture_that_never_gets_within_is_beyond_not_recovering(errors):
    beyond, recovering = _Excess(POINT, np.array(errors), SLACK)
    assert recovering.size == 0
    finite = [e for e in errors if math.isfinite(e) and e > 1e-4]
    np.testing.assert_allclose(beyond, np.array(finite) - 1e-4)


def test_the_summary_names_what_left_and_what_recovered():
    errors = np.array([6e-4, 2e-4, 0.0, 3e-4])
    entry = _BeyondTolerance({"point": [(*_Excess(POINT, errors, SLACK), 4)]}, {"point": POINT})
    assert entry == {
        "point": {
            "ticks": 1,
            "of": 4,
            "max": pytest.approx(0.2),
            "unit": "mm",
            "recovering_ticks": 2,
            "recovering_from": pytest.approx(0.5),
        }
    }
    metrics = _summary(trials=1, ticks=4, beyond_tolerance=entry)
    printed = FormatMetrics(metrics).splitlines()
    assert "beyond tolerance: point on 1 of 4 ticks (by up to 0.2 mm)" in printed
    approaching = "taken over outside tolerance, approaching it: point from 0.5 mm over 2 ticks"
    assert approaching in printed


def test_the_summary_says_why_it_held_first_and_last():
    logs = [
        SimpleNamespace(meta={"seed": 3, "first_reports": []}),
        SimpleNamespace(
            meta={
                "seed": 4,
                "first_reports": [
                    {
                        "reason": "infeasible",
                        "t": 0.25,
                        "fixtures": ["far"],
                        "message": "no step",
                        "last": {"t": 0.5, "fixtures": ["far"], "message": "no step"},
                    }
                ],
            }
        ),
        SimpleNamespace(
            meta={
                "seed": 5,
                "first_reports": [
                    {"reason": "infeasible", "t": 0.01, "fixtures": ["near"], "message": "later"}
                ],
            }
        ),
        SimpleNamespace(meta={"seed": 6}),  # a log written before first reports were kept
    ]
    first = _FirstReports(logs)
    # The first from the first trial it came in; the last from the last (a log written before
    # the last was kept gives its first).
    assert first == {
        "infeasible": {
            "t": 0.25,
            "seed": 4,
            "fixtures": ["far"],
            "message": "no step",
            "last": {"t": 0.01, "seed": 5, "fixtures": ["near"], "message": "later"},
        }
    }
    metrics = _summary(trials=4, ticks=4, status_counts={"infeasible": 9}, first_reports=first)
    printed = FormatMetrics(metrics).splitlines()
    assert printed[2] == "holds: infeasible 9"
    assert printed[3] == "  first infeasible at 0.25 s (seed 4): no step"
    assert printed[4] == "  last infeasible at 0.01 s (seed 5): later"
    # The same message again is not repeated.
    first["infeasible"]["last"]["message"] = "no step"
    assert not FormatMetrics(metrics).splitlines()[4].startswith("  last")


def test_within_the_solvers_slack_is_within_tolerance():
    beyond, recovering = _Excess(POINT, np.array([0.0, 1e-4 + 0.5 * SLACK, 0.0]), SLACK)
    assert beyond.size == 0 and recovering.size == 0
    assert _BeyondTolerance({"point": [(beyond, recovering, 3)]}, {"point": POINT}) == {}


def test_joints_read_on_a_position_limit_are_counted_and_named():
    # A path out of reach stalls with every tick OK: the summary says which joint stopped it.
    from vf_drake.fixtures.joint_limits import JointLimits
    from vf_drake.metrics import _AtJointLimits

    q = np.array([[0.0, 0.0], [0.0, 0.5], [-1.0, 0.99999], [-0.999995, 1.0]])
    log = SimpleNamespace(t=np.arange(4) * 1e-3, q=q, meta={"joints": ["x", "y"], "seed": 7})
    log.robot_read = lambda: log
    limits = JointLimits([-1.0, -1.0], [1.0, 1.0], [1.0, 1.0])
    at = _AtJointLimits([log, log], limits)
    assert at == {
        "x (lower)": {"ticks": 4, "of": 8, "first_t": 0.002, "seed": 7},
        "y (upper)": {"ticks": 4, "of": 8, "first_t": 0.002, "seed": 7},
    }
    metrics = _summary(trials=2, ticks=8, at_joint_limits=at)
    assert (
        "at joint limits: x (lower) on 4 of 8 ticks (from 0.002 s, seed 7), y (upper) on 4 of 8 "
        "ticks (from 0.002 s, seed 7)"
    ) in FormatMetrics(metrics).splitlines()
    metrics["at_joint_limits"] = {}
    assert "at joint limits: none" in FormatMetrics(metrics).splitlines()
