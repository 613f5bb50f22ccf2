"""Sequencer: steps a multi-phase task forward when the phase's goals are reached."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vf_drake.checks import finite_positive
from vf_drake.errors import FixtureError

# Discrete state layout: [phase, consecutive checks with every goal met, phase start time].
_PHASE, _MET, _START = range(3)
#: The ``met`` value that skips the next check (see the class docstring).
_SKIP = -1.0


class Sequencer(LeafSystem):
    """Switches to the next phase once every goal of the current one has been met for a while.

    Generic over tasks: it knows only each phase's goal thresholds (from
    :class:`~vf_drake.problem.Phase`). A goal is met when ``|error| ≤ threshold``; NaN is never
    met. A phase without goals, and the last phase, never end.

    The first check in every phase (and at the start) is skipped: the controller's
    ``goal_errors`` port holds the errors of its previous tick, which was still in the
    previous phase (or, at the start, none: the port's initial NaN), so comparing them with the
    new phase's thresholds could count a goal as met that was never measured.

    .. pydrake_system::

        name: Sequencer
        input_ports:
        - goal_errors
        output_ports:
        - phase
        - phase_start_time

    Input ports:
        goal_errors: The active phase's goal errors (m or rad), size G — the controller's
            ``goal_errors`` port.

    Output ports:
        phase: The active phase index, size 1 (a float holding an integer).
        phase_start_time: When the active phase began (s), size 1.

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
        finite_positive(period, "period", "s")
        if dwell < 1:
            raise FixtureError(f"dwell must be ≥ 1; got {dwell}")
        if not 0 <= initial_phase < len(phases):
            raise FixtureError(f"initial_phase must be in 0..{len(phases) - 1}")
        self._thresholds = [np.array([g.threshold for g in p.goals]) for p in phases]
        self.phase_names = [p.name for p in phases]
        self._dwell = dwell
        size = max(len(t) for t in self._thresholds)
        self._errors = self.DeclareVectorInputPort("goal_errors", size)
        self._state = self.DeclareDiscreteState(np.array([float(initial_phase), _SKIP, 0.0]))
        self.DeclareVectorOutputPort("phase", 1, self._CalcPhase, {self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "phase_start_time", 1, self._CalcStartTime, {self.xd_ticket()}
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)

    def _CalcPhase(self, context, output: BasicVector):
        output.SetAtIndex(0, context.get_discrete_state(self._state).GetAtIndex(_PHASE))

    def _CalcStartTime(self, context, output: BasicVector):
        output.SetAtIndex(0, context.get_discrete_state(self._state).GetAtIndex(_START))

    def _Update(self, context, discrete_state):
        phase, met, start = context.get_discrete_state(self._state).value()
        phase = int(phase)
        thresholds = self._thresholds[phase]
        if thresholds.size == 0 or phase == len(self._thresholds) - 1:
            return
        if met == _SKIP:
            met = 0.0
        else:
            errors = self._errors.Eval(context)[: thresholds.size]
            met = met + 1.0 if np.all(np.abs(errors) <= thresholds) else 0.0
        if met >= self._dwell:
            phase, met, start = phase + 1, _SKIP, context.get_time()
        discrete_state.set_value(self._state, np.array([float(phase), met, start]))
