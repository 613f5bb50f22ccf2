"""What the two path tasks share: the surgeon's push along the path and the settings for it.

In path following (§22.4.1) and along the sinus passage the simulated surgeon pushes the tip
along the tangent at its closest point of the path, easing off over the last
``stop_distance``; the path phase ends once the tip has come along the path to within
``end_threshold`` of its end (:class:`RemainingPath`), and the tip must start at the path's
start.
"""

import numpy as np

from vf_drake.checks import choice, integer, non_negative, positive
from vf_drake.curves import CurveLine, PathCurve
from vf_drake.errors import ScenarioError
from vf_drake.fixtures.base import REPRESENTATIONS, Fixture, FixtureRows

#: The tip may start at most this far from the path (m).
MAX_START_DISTANCE = 0.002


def CheckPathSettings(fail, config) -> None:
    """Checks the settings both path tasks have (``degree``, ``tolerance``,
    ``representation``, ``push_speed``, ``stop_distance``, ``end_threshold``)."""
    integer(fail, "task.degree", config.degree, 1, 7)
    positive(fail, "task.tolerance", config.tolerance, upper=0.01)
    choice(fail, "task.representation", config.representation, REPRESENTATIONS)
    positive(fail, "task.push_speed", config.push_speed, upper=0.05)
    non_negative(fail, "task.stop_distance", config.stop_distance, upper=0.1)
    positive(fail, "task.end_threshold", config.end_threshold, upper=0.01)


def PushVelocity(line: CurveLine, curve: PathCurve, p_WT, speed: float, stop_distance: float):
    """The surgeon's intended tip velocity in world (m/s), shape (3,).

    ``speed`` (m/s) along the tangent at the closest point of ``line`` (which follows
    ``curve``) to the tip at ``p_WT``, scaled down linearly over the last ``stop_distance`` (m)
    of the path; zero past its end.
    """
    c = line.closest(p_WT)
    remaining = curve.remaining(c.parameter)
    if stop_distance > 0:
        scale = min(remaining / stop_distance, 1.0)
    else:
        scale = float(remaining > 0)
    return speed * scale * c.tangent


def CheckStartOnPath(curve: PathCurve, p_WT, *, field: str, fix: str, digits: int) -> None:
    """Raises ``ScenarioError`` on ``field`` if the tip at ``p_WT`` (m) starts more than
    :data:`MAX_START_DISTANCE` from the path's start (not merely from the path: a tip half-way
    along, or at the end of vertices typed in reverse, would skip what lies behind it); ``fix``
    says what to move (e.g. "the phantom"), and the message gives the tip's position rounded to
    ``digits``."""
    start_W = curve.point(curve.start)
    start = float(np.linalg.norm(np.asarray(p_WT, dtype=float) - start_W))
    if start > MAX_START_DISTANCE:
        where = (np.round(p_WT, digits) + 0.0).tolist()  # + 0.0: no -0.0
        along = float(curve.distances(p_WT)[0]) <= MAX_START_DISTANCE
        hint = (
            " (it is on the path, but not at its start: are the points in order?)" if along else ""
        )
        raise ScenarioError(
            f"field '{field}': the tool tip starts {start * 1e3:.3g} mm from the path's start "
            f"(at most {MAX_START_DISTANCE * 1e3:g} mm){hint}; move {fix} so that the path "
            f"starts at the tip, {where} m in world"
        )


class RemainingPath(Fixture):
    """A goal's measure: the arc length (m) from the tip's tracked closest point on a curve to
    the curve's end.

    The closest point is ``line.last``, which the fixture holding the tip on ``line`` updates
    each tick before the goals are measured (it must be in the same phase). The goal is thus
    reached only once the tip has come along the path, not where the path passes near its own
    end (a U-turn, a loop) by straight-line distance; and a tip carried past the end by a long
    step, its closest point clamped there, is at the end. Never in a program: no bound, no
    objective.

    Args:
        name: Unique name.
        frame: The tip's task frame.
        line: The tip's :class:`~vf_drake.curves.CurveLine`.
    """

    bound_dimension = 0
    has_error = False

    def __init__(self, name: str, frame, line: CurveLine):
        super().__init__(name, frame, tolerance=0.0)
        self.line = line

    def error(self, kinematics) -> float:
        return self.line.curve.remaining(self.line.last.parameter)

    def compute_rows(self, kinematics, V_desired, period) -> FixtureRows:
        empty = np.zeros((0, kinematics.J_WF.shape[1]))
        return FixtureRows(empty, np.zeros(0), empty, np.zeros(0), self.error(kinematics))
