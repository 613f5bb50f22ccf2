"""One Diagram simulated again runs as it did: no run state kept outside the Context survives.

A Monte-Carlo user, or a test, may simulate one built Diagram more than once: a fresh
Simulator on a new default context each time (as a trial does), or the same Simulator with its
context reset to the default and initialized again. What the Python objects track from tick to
tick (a path's closest point, the program's backoffs) is forgotten at initialization, so each
run is the first one's, to the bit.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from vf_drake import FollowInput, StayOnPoint, VirtualFixtureProblem
from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.diagram import BuildSimulation
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import StartContext

from mixed_arm import Q0

#: Simulated time of each run (s).
DURATION = 0.4
#: The logged signals compared; ``status`` holds the tick's wall time, which differs.
SIGNALS = ("state", "q_cmd", "user_input", "fixture_errors", "goal_errors", "phase", "twist")


def _Simulate(sim, seed: int, simulator=None):
    """Simulates ``sim``'s Diagram for :data:`DURATION` as a trial does (seeded, the robot and
    its command at q0) and returns (the logged signals by name, the Simulator). A new context
    and Simulator; or, given ``simulator``, its context reset to the Diagram's default."""
    if simulator is None:
        simulator = Simulator(sim.diagram, StartContext(sim, seed))
    else:
        StartContext(sim, seed, simulator.get_mutable_context())
    context = simulator.get_context()
    simulator.Initialize()
    simulator.AdvanceTo(DURATION)
    data = sim.logger.FindLog(context).data().T
    return {name: data[:, sim.log_layout[name]].copy() for name in SIGNALS}, simulator


def _AssertReruns(scenario):
    """Simulates one Diagram of ``scenario`` three times (twice in a fresh Simulator, then in
    the second's, reset) and asserts the logs are identical; returns its Simulation."""
    sim = BuildSimulation(scenario)
    first, _ = _Simulate(sim, scenario.seed)
    again, simulator = _Simulate(sim, scenario.seed)
    reset, _ = _Simulate(sim, scenario.seed, simulator)
    for name in SIGNALS:
        np.testing.assert_array_equal(again[name], first[name], err_msg=f"new Simulator: {name}")
        np.testing.assert_array_equal(reset[name], first[name], err_msg=f"reset context: {name}")
    return sim


def _scenario(name: str):
    return LoadScenario(DIAGRAMS_DIR / f"{name}.yaml", duration=DURATION)


def test_path_following_with_a_u_turn_reruns_as_it_ran():
    """A path whose return leg passes 1 mm from its start, pushed along fast enough to come
    back along it within the run: the surgeon's closest point, tracked by the first run to the leg
    beside the start, had started the second run there, pushing the other way."""
    scenario = _scenario("path_following")
    scenario.task.vertices = [[0.0, 0.0], [0.004, 0.0], [0.004, 0.001], [0.0, 0.001]]
    scenario.task.sample_spacing = 5e-4
    scenario.task.push_speed = 0.03
    task = _AssertReruns(scenario).task
    # Each run came back along the leg beside the start, to within 1 mm of the path's end.
    assert task.curve.remaining(task.tip_line.last.parameter) < 1e-3


@pytest.mark.parametrize("name", ["path_following", "sinus_path"])
def test_a_shipped_path_scenario_reruns_as_it_ran(name):
    _AssertReruns(_scenario(name))


def test_the_problems_reset_forgets_the_close_in_backoff(arm, tip):
    """A pivot 0.5 mm outside its tolerance beside a heavier FollowInput and no input: closing
    in falls back and backs off (:mod:`vf_drake.program`). Reset, the problem closes in on its
    first tick as a new one does, the hand now pushing toward the pivot; the backoff left from
    the last run had skipped it (its step 56 % of a new problem's)."""
    p_W0 = VirtualFixtureProblem(arm, [FollowInput("f", tip)]).FrameKinematics(Q0, "tip").p_WF

    def problem():
        pivot = StayOnPoint("pivot", tip, p_W0 + [5e-4, 0.0, 0.0], tolerance=1e-4)
        return VirtualFixtureProblem(arm, [pivot, FollowInput("hand", tip, weight=4.0)])

    used = problem()
    q = Q0.copy()
    for _ in range(40):
        q = q + used.Solve(q, np.zeros(6), 1e-3).report.dq
    used.Reset()
    toward = np.array([0, 0, 0, 1e-3, 0, 0])  # 1 mm/s
    reset = used.Solve(Q0, toward, 1e-3).report
    new = problem().Solve(Q0, toward, 1e-3).report
    np.testing.assert_array_equal(reset.dq, new.dq)
    assert reset.solver_called == new.solver_called
