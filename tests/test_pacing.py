"""SpinPacer: real-time pacing by busy-waiting, and lcm runs paced as ``plant.pacing`` says."""

import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem

import vf_drake.simulation
from vf_drake.errors import ScenarioError
from vf_drake.pacing import PACINGS, POLL_PERIOD, SpinPacer

from scenario_tasks import checked_scenario, line_on_lcm

H = 1e-3


class Ticker(LeafSystem):
    """Notes the wall clock at each of its periodic updates; ``stall_at`` (s of simulated
    time) stalls the loop once for ``stall`` s of wall time."""

    def __init__(self, stall_at=None, stall=0.0, period=H):
        super().__init__()
        self.walls, self.times = [], []
        self._stall_at, self._stall = stall_at, stall
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Tick)

    def _Tick(self, context, discrete_state):
        t = context.get_time()
        self.walls.append(time.perf_counter())
        self.times.append(t)
        if self._stall_at is not None and abs(t - self._stall_at) < H / 2:
            end = time.perf_counter() + self._stall
            while time.perf_counter() < end:
                pass


def paced(ticker, duration, rate=1.0, period=H):
    """Runs ``ticker`` for ``duration`` s under a SpinPacer; returns the wall clock it paced
    simulated time 0 from. (A clock read after ``Initialize`` would be later than that by
    however long this shared machine took to return from it: up to 0.5 ms was seen.)"""
    simulator = Simulator(ticker)
    pacer = SpinPacer(simulator, period, rate)
    pacer.Initialize()
    pacer.AdvanceTo(duration)
    assert simulator.get_context().get_time() == duration
    return pacer.wall_start


def test_no_tick_starts_before_its_wall_clock_time(monkeypatch):
    """Each tick waits for its time in a busy loop (it never sleeps), and none is early."""

    def no_sleep(seconds):
        raise AssertionError("SpinPacer slept")

    monkeypatch.setattr(time, "sleep", no_sleep)
    ticker = Ticker()
    start = paced(ticker, 0.1)
    t, wall = np.array(ticker.times), np.array(ticker.walls) - start
    assert len(t) >= 100 and np.all(np.diff(t) > 0)
    assert np.all(wall >= t - 1e-4)


def test_the_rate_scales_the_schedule():
    ticker = Ticker()
    start = paced(ticker, 0.1, rate=2.0)
    t, wall = np.array(ticker.times), np.array(ticker.walls) - start
    assert np.all(wall >= t / 2.0 - 1e-4)
    assert t[-1] >= 0.099


def test_after_a_stall_the_missed_ticks_run_at_once_then_the_schedule_resumes():
    """As with Drake's pacing: a loop that fell behind catches up back to back (the
    controller's wall-clock check holds those ticks), then waits for each tick again."""
    ticker = Ticker(stall_at=0.02, stall=0.03)
    start = paced(ticker, 0.1)
    t, wall = np.array(ticker.times), np.array(ticker.walls) - start
    behind = wall - t
    after = t > 0.02 + H / 2
    assert behind[after][0] >= 0.02  # the first tick after the stall is ≥ 20 ms late
    caught_up = t >= 0.08
    assert np.all(behind[caught_up] >= -1e-4)  # on schedule again, never early
    assert np.median(behind[caught_up]) < 0.01


def test_advance_stops_exactly_at_the_final_time_off_the_grid():
    ticker = Ticker()
    simulator = Simulator(ticker)
    pacer = SpinPacer(simulator, H)
    assert pacer.wall_start is None
    pacer.Initialize()
    assert pacer.wall_start <= time.perf_counter()
    pacer.AdvanceTo(0.0105)
    assert simulator.get_context().get_time() == 0.0105
    pacer.AdvanceTo(0.012)
    assert simulator.get_context().get_time() == pytest.approx(0.012, abs=1e-15)
    # Ticks 0 … 11 ms; the update at 12 ms is taken by the next step, as in Drake's AdvanceTo.
    assert len(ticker.times) == 12


@pytest.mark.parametrize("period", [0.04, 0.15, 0.0025, 2e-4])
def test_a_long_period_is_split_into_stops_at_most_a_millisecond_apart(period):
    """Each stop handles the LCM, so the state a tick reads is at most 1 ms old; the ticks
    themselves are stops, at Drake's own n·h."""
    pacer = SpinPacer(Simulator(Ticker()), period)
    stops, t = [], 0.0
    while t < 0.5:
        t = pacer.NextStop(t)
        stops.append(t)
    assert np.all(np.diff(stops) > 0) and np.max(np.diff(stops)) <= POLL_PERIOD * (1 + 1e-9)
    ticks = [n * period for n in range(1, int(0.5 / period + 1e-9) + 1)]
    assert set(ticks) <= set(stops)


def test_ticks_of_a_long_period_wait_for_their_time():
    ticker = Ticker(period=0.01)
    start = paced(ticker, 0.05, period=0.01)
    t, wall = np.array(ticker.times), np.array(ticker.walls) - start
    assert list(t) == [n * 0.01 for n in range(5)] and np.all(wall >= t - 1e-4)


@pytest.mark.parametrize("step, rate", [(0.0, 1.0), (H, float("nan")), (H, -1.0), ("1", 1.0)])
def test_bad_pacing_arguments_are_one_line(step, rate):
    with pytest.raises(ValueError, match="must be finite and > 0"):
        SpinPacer(Simulator(Ticker()), step, rate)


def test_advancing_before_initialize_is_refused():
    with pytest.raises(RuntimeError, match="before Initialize"):
        SpinPacer(Simulator(Ticker()), H).AdvanceTo(0.01)


@pytest.mark.parametrize("pacing", PACINGS)
def test_an_lcm_run_is_paced_as_its_scenario_says(pacing, monkeypatch):
    """``plant.pacing: spin`` (the default) runs the trial under a SpinPacer; ``sleep`` under
    Drake's own real-time rate. The robot is absent here: the run stops for want of a first
    state, after the pacer was made."""
    made = []

    class Spy(SpinPacer):
        def __init__(self, *args, **kwargs):
            made.append(args)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(vf_drake.simulation, "SpinPacer", Spy)
    scenario = checked_scenario(line_on_lcm(duration=0.05, first_state_timeout=0.05))
    assert scenario.plant.pacing == "spin"  # the default
    scenario.plant.pacing = pacing
    with pytest.raises(Exception, match="no good robot state"):
        vf_drake.simulation.RunScenario(scenario, progress=False)
    assert len(made) == (1 if pacing == "spin" else 0)
    if made:
        assert made[0][1:] == (scenario.control_period, 1.0)  # each tick, at real time


def test_an_unknown_pacing_is_a_one_line_error():
    with pytest.raises(ScenarioError, match=r"field 'plant\.pacing': must be .*'spin'"):
        checked_scenario(line_on_lcm(duration=0.05, first_state_timeout=0.05), pacing="busy")
