"""Sequencer: steps a multi-phase task forward when the phase's goals are reached."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vf_drake.errors import FixtureError


class Sequencer(LeafSystem):
    """Switches to the next phase once every goal of the current one has been met for a while.

    Generic over tasks: it knows only each phase's goal thresholds (from
    :class:`~vf_drake.problem.Phase`). A goal is met when ``|error| ≤ threshold``.

    .. pydrake_system::

        name: Sequencer
        input_ports:
        - goal_errors
        output_ports:
        - phase

    Input ports:
        goal_errors: The active phase's goal errors (m or rad), size G — the controller's
            ``goal_errors`` port.

    Output ports:
        phase: The active phase index, size 1 (a float holding an integer).

    Args:
        phases: The task's phases, in order.
        period: How often the goals are checked (s); the control period.
        dwell: Consecutive checks with every goal met before switching (≥ 1).
        initial_phase: The phase to start in.
    """

    def __init__(self, phases, *, period: float, dwell: int = 5, initial_phase: int = 0):
        super().__init__()
        if not phases:
            raise FixtureError("a Sequencer needs at least one phase")
        if dwell < 1:
            raise FixtureError(f"dwell must be ≥ 1; got {dwell}")
        if not 0 <= initial_phase < len(phases):
            raise FixtureError(f"initial_phase must be in 0..{len(phases) - 1}")
        self._thresholds = [np.array([g.threshold for g in p.goals]) for p in phases]
        self.phase_names = [p.name for p in phases]
        self._dwell = dwell
        size = max(len(t) for t in self._thresholds)
        self._errors = self.DeclareVectorInputPort("goal_errors", size)
        # State: [phase, consecutive checks with all goals met].
        self._state = self.DeclareDiscreteState(np.array([float(initial_phase), 0.0]))
        self.DeclareVectorOutputPort("phase", 1, self._CalcPhase, {self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)

    def _CalcPhase(self, context, output: BasicVector):
        output.SetAtIndex(0, context.get_discrete_state(self._state).GetAtIndex(0))

    def _Update(self, context, discrete_state):
        phase, met = context.get_discrete_state(self._state).value()
        phase = int(phase)
        thresholds = self._thresholds[phase]
        last = phase == len(self._thresholds) - 1
        if thresholds.size == 0 or last:
            return
        errors = self._errors.Eval(context)[: thresholds.size]
        if np.all(np.isfinite(errors)) and np.all(np.abs(errors) <= thresholds):
            met += 1
        else:
            met = 0
        if met >= self._dwell:
            phase, met = phase + 1, 0
        discrete_state.set_value(self._state, np.array([float(phase), float(met)]))
