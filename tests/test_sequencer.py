"""Sequencer: a phase ends once every goal has been met for ``dwell`` consecutive checks."""

import math
import re

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from vf_drake import FixtureError, Goal, Phase, StayOnPoint, TaskFrame
from vf_drake.sequencer import Sequencer

H = 0.001
FRAME = TaskFrame("tip", "tool")


def _phase(name, *thresholds):
    measure = StayOnPoint(f"{name}_measure", FRAME, [0.0, 0.0, 0.0])
    return Phase(name, [measure], [Goal(measure, t) for t in thresholds])


class Bench:
    """A Sequencer alone, its goal errors set by hand, stepped one check at a time."""

    def __init__(self, phases, **kw):
        self.sequencer = Sequencer(phases, period=H, **kw)
        self.context = self.sequencer.CreateDefaultContext()
        self.set_errors(np.full(self.sequencer.get_input_port().size(), 1.0))
        self.simulator = Simulator(self.sequencer, self.context)
        self.simulator.Initialize()
        self.checks = 0

    def set_errors(self, errors):
        self.sequencer.get_input_port().FixValue(self.context, np.asarray(errors, dtype=float))

    def step(self, checks=1):
        """Runs ``checks`` more periodic checks (the first is at t = 0)."""
        for _ in range(checks):
            self.simulator.AdvanceTo(self.checks * H + 0.5 * H)
            self.checks += 1

    @property
    def phase(self) -> int:
        return int(self.sequencer.GetOutputPort("phase").Eval(self.context)[0])

    @property
    def start_time(self) -> float:
        return float(self.sequencer.GetOutputPort("phase_start_time").Eval(self.context)[0])


def test_ports_are_the_goal_errors_in_and_the_phase_out():
    s = Sequencer([_phase("a", 0.1, 0.2), _phase("b", 0.1), _phase("c")], period=H)
    assert s.get_input_port().get_name() == "goal_errors"
    assert s.get_input_port().size() == 2  # the most goals of any phase
    assert s.GetOutputPort("phase").size() == 1
    assert s.GetOutputPort("phase_start_time").size() == 1
    assert s.phase_names == ["a", "b", "c"]


def test_stays_while_a_goal_is_not_met():
    bench = Bench([_phase("a", 0.1), _phase("b")])
    bench.set_errors([0.2])
    bench.step(50)
    assert bench.phase == 0 and bench.start_time == 0.0


def test_switches_after_dwell_met_checks_not_counting_the_first():
    dwell = 5
    bench = Bench([_phase("a", 0.1), _phase("b", 0.1), _phase("c")], dwell=dwell)
    bench.set_errors([0.05])
    # The check at t = 0 is skipped; checks 1..dwell count, and the last one switches.
    bench.step(dwell)
    assert bench.phase == 0
    bench.step()
    assert bench.phase == 1
    assert bench.start_time == pytest.approx(dwell * H)
    # In the new phase too the first check is skipped, even though the errors are met.
    bench.step(dwell)
    assert bench.phase == 1
    bench.step()
    assert bench.phase == 2
    assert bench.start_time == pytest.approx(2 * dwell * H + H)


def test_an_unmet_check_resets_the_count():
    bench = Bench([_phase("a", 0.1), _phase("b")], dwell=4)
    bench.set_errors([0.05])
    bench.step(4)  # skipped + 3 met
    bench.set_errors([0.5])
    bench.step()
    bench.set_errors([0.05])
    bench.step(3)
    assert bench.phase == 0, "three met checks after the reset are not four"
    bench.step()
    assert bench.phase == 1


def test_every_goal_must_be_met_and_signs_do_not_matter():
    bench = Bench([_phase("a", 0.1, 0.01), _phase("b")], dwell=2)
    bench.set_errors([0.05, 0.02])
    bench.step(10)
    assert bench.phase == 0
    bench.set_errors([-0.05, -0.005])  # |error| is compared
    bench.step(3)
    assert bench.phase == 1


def test_nan_errors_are_never_met():
    bench = Bench([_phase("a", 0.1), _phase("b")], dwell=1)
    bench.set_errors([math.nan])
    bench.step(20)
    assert bench.phase == 0


def test_only_the_phase_own_goals_are_compared():
    # Phase b has one goal; the second entry (padding, or a stale value) is ignored.
    bench = Bench([_phase("a", 0.1, 0.1), _phase("b", 0.1), _phase("c")], dwell=1)
    bench.set_errors([0.05, 0.05])
    bench.step(3)
    assert bench.phase == 1
    bench.set_errors([0.05, 99.0])
    bench.step(2)
    assert bench.phase == 2


def test_the_last_phase_and_phases_without_goals_never_end():
    bench = Bench([_phase("a"), _phase("b", 0.1)], dwell=1)
    bench.set_errors([0.0])
    bench.step(20)
    assert bench.phase == 0, "a phase without goals waits for ever"
    last = Bench([_phase("a", 0.1), _phase("b", 0.1)], dwell=1)
    last.set_errors([0.0])
    last.step(20)
    assert last.phase == 1


def test_initial_phase_is_respected():
    bench = Bench([_phase("a", 0.1), _phase("b", 0.1), _phase("c")], dwell=1, initial_phase=1)
    assert bench.phase == 1
    bench.set_errors([0.0])
    bench.step(2)
    assert bench.phase == 2


@pytest.mark.parametrize(
    ("phases", "kw", "message"),
    [
        ([], {}, "a Sequencer needs at least one phase"),
        ([_phase("a")], {"dwell": 0}, "dwell must be ≥ 1; got 0"),
        ([_phase("a"), _phase("b")], {"initial_phase": 2}, "initial_phase must be in 0..1"),
        ([_phase("a")], {"period": 0.0}, "period must be finite and > 0 s; got 0.0"),
    ],
)
def test_bad_arguments_raise(phases, kw, message):
    kw = {"period": H, **kw}
    with pytest.raises(FixtureError) as info:
        Sequencer(phases, **kw)
    assert str(info.value) == message


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda m: Phase("a", [m], [1]), "phase 'a': goals must be Goals; got a int"),
        (lambda m: Phase("a", [m], Goal(m, 0.1)), "phase 'a': goals must be a list of Goals"),
        (lambda m: Goal("x", 1e-3), "a goal's measure must be a Fixture; got a str"),
        (lambda m: Goal(m, "a"), "goal 'm': threshold must be finite and ≥ 0; got 'a'"),
        (lambda m: Goal(m, -1.0), "goal 'm': threshold must be finite and ≥ 0; got -1.0"),
    ],
    ids=["goal_int", "lone_goal", "measure_str", "threshold_str", "threshold_negative"],
)
def test_malformed_goals_are_refused_when_made(make, message):
    # A goal not a Goal had raised an AttributeError from inside VirtualFixtureProblem.
    with pytest.raises(FixtureError, match=f"^{re.escape(message)}"):
        make(StayOnPoint("m", FRAME, [0.0, 0.0, 0.0]))
