"""FIXTURE_LOST: the robot found beyond a fixture's capture, after it had been within it.

A step the program takes keeps a fixture's error within its capture, to first order: within
it the bound holds the error to its tolerance (or, outside, keeps it from growing). A measured
error farther outside the tolerance than
:attr:`~vf_drake.fixtures.base.Fixture.capture_distance`, on a fixture that was within its
capture on an earlier tick of the same phase, where the last command sent the robot within it,
therefore means the robot did not go where it was sent: a servo that cannot hold it (no
gravity compensation, soft gains), a collision, a push or noisy readings. (Where the command
was beyond the capture too, the step's second-order term took it there, at a long period:
the fixture is then one the user brings in.) Stepping on from the reading would follow the
robot off the fixture with every tick OK (a serial arm without gravity compensation fell
249 mm off a 0.1 mm pivot in 1 s so); the tick holds instead, where the last command sent the
robot (within the capture), until the robot is back within it — a push that ends, or a servo
that catches up, clears the hold — or the user relaxes (the controller's ``relax`` input: the
user then brings the tool back, as for a fixture that starts beyond its capture). A fixture
with ``capture_distance = inf`` is never lost.
"""

import logging

import numpy as np

from vf_drake.safety import Status, TickReport

_log = logging.getLogger("vf_drake")


#: The flags' values: not (yet) within the capture in this phase, within it, lost since.
NOT_CAPTURED, CAPTURED, LOST = 0.0, 1.0, 2.0


class CaptureWatch:
    """Which fixtures were within their capture, and the hold when one is found beyond it.

    The flags live in the controller's Context (:meth:`initial_flags`): entry i is fixture
    i's (in the problem's column order) :data:`NOT_CAPTURED`, :data:`CAPTURED` or
    :data:`LOST` in the current phase; the last entry is that phase (NaN before the first
    tick).
    """

    def __init__(self, fixtures, num_joints: int, num_phases: int):
        """``fixtures``: the problem's fixtures, in the order of its ``fixture_errors``; their
        tolerances and capture distances as built. ``num_phases``: how many phases it has."""
        self._num_phases = num_phases
        # Fixtures with no error of their own (an objective term, a speed cap) are never lost.
        self._watched = [
            (i, f, *f.capture_interval())
            for i, f in enumerate(fixtures)
            if f.has_error and f.capture_distance < np.inf
        ]
        self._size = len(fixtures) + 1
        self._hold_step = np.zeros(num_joints)

    def initial_flags(self) -> np.ndarray:
        """The flags of a run that has not ticked: none captured, no phase, shape (F + 1,)."""
        flags = np.zeros(self._size)
        flags[-1] = np.nan
        return flags

    def NeedsReading(self, errors: np.ndarray, flags: np.ndarray, phase: int) -> bool:
        """Whether :meth:`Check` must see the robot's own errors this tick, not ``errors`` (the
        command's, stepping from the command; shape (F,), NaN for fixtures not in ``phase``):
        a new phase, or a fixture of this phase not captured (not yet, or lost). Whether a
        fixture is within its capture is the robot's to say: judged on the command's errors,
        a fixture the user brought in (or released by relaxing) was captured while the robot
        lagged beyond it, and then lost on the next reading of the robot."""
        marks = flags.tolist()
        if marks[-1] != phase:
            return True
        values = errors.tolist()
        return any(marks[i] != CAPTURED and values[i] == values[i] for i, *_ in self._watched)

    def Check(self, errors: np.ndarray, flags: np.ndarray, phase: int, relaxed: bool, sent):
        """Updates ``flags`` (in place) from this tick's ``errors`` (SI, shape (F,), NaN where
        not measured) and returns the FIXTURE_LOST :class:`TickReport`, or None.

        ``sent()`` gives the errors (shape (F,)) where the last command sent the robot; it is
        called only when a captured fixture is first found beyond its capture. If the command
        was beyond it too, the step itself took the fixture out (its second-order term, at a
        long period), not the robot: the fixture is then one the user brings in, as it is
        after the relax action (while ``relaxed`` nothing is lost). A phase that is none of the
        problem's (< 0, or past the last: the tick holds anyway) leaves the flags as they are:
        one tick of a bad phase had cleared a lost fixture's flag, and the robot went on.
        """
        if not 0 <= phase < self._num_phases:
            return None
        if flags[-1] != phase:  # a new phase (or the first tick): its fixtures start afresh
            flags[:] = NOT_CAPTURED
            flags[-1] = phase
        values = errors.tolist()
        marks = flags.tolist()
        lost = None
        sent_errors = None
        for i, fixture, lo, hi in self._watched:
            error = values[i]
            if lo <= error <= hi:  # within the capture: the common case, one comparison
                if marks[i] != CAPTURED:
                    flags[i] = CAPTURED
                continue
            if error != error:  # NaN: not in this phase, or not measured this tick
                continue
            mark = marks[i]
            if relaxed or mark == NOT_CAPTURED:
                flags[i] = NOT_CAPTURED
                continue
            if mark == CAPTURED:  # just left: did the robot leave, or the command?
                if sent_errors is None:
                    sent_errors = sent().tolist()
                commanded = sent_errors[i]
                # NaN (not measured there) counts as within: the robot is the one found out.
                command_left = commanded == commanded and not lo <= commanded <= hi
                mark = NOT_CAPTURED if command_left else LOST
                flags[i] = mark
            if mark == LOST and lost is None:
                lost = (fixture, fixture.violation(error))
        return None if lost is None else self._Report(*lost)

    def WarnBeyondCapture(self, errors: np.ndarray) -> None:
        """Logs a warning for each fixture whose error at the start, ``errors`` (SI, shape
        (F,)), lies beyond its capture distance: it will not pull the tool in (most often a
        sign or a unit wrong in its target)."""
        values = errors.tolist()
        for i, fixture, lo, hi in self._watched:
            error = values[i]
            if lo <= error <= hi or error != error:
                continue
            excess = fixture.violation(error)
            scale, unit = fixture.error_unit
            _log.warning(
                "fixture '%s' starts %.4g %s outside its tolerance, beyond its capture "
                "distance (%.4g %s): it will not pull the tool in on its own, only keep "
                "the error from growing while the user brings the tool in (a sign or a "
                "unit wrong in its target?)",
                fixture.name,
                excess * scale,
                unit,
                fixture.capture_distance * scale,
                unit,
            )

    def _Report(self, fixture, excess: float) -> TickReport:
        scale, unit = fixture.error_unit
        message = (
            f"the robot is {excess * scale:.4g} {unit} outside fixture '{fixture.name}' "
            f"(tolerance {fixture.tolerance * scale:.4g} {unit}), beyond its capture distance "
            f"({fixture.capture_distance * scale:.4g} {unit}), after it had been within it: it "
            "did not follow the command (a servo without gravity compensation or too soft, a "
            "collision, a push, noisy readings); holding where it was sent, within it, until "
            "the robot is back within the capture (or the user relaxes, where the input has a "
            "relax action)"
        )
        return TickReport(Status.FIXTURE_LOST, (fixture.name,), message, self._hold_step)
