"""What the two path tasks share: the surgeon's push along the path and the settings for it.

In path following (§22.4.1) and along the sinus passage the simulated surgeon pushes the tip
along the tangent at its closest point of the path, easing off over the last
``stop_distance``; the path phase ends ``end_threshold`` from the path's end, and the tip must
start on the path.
"""

import numpy as np

from vf_drake.checks import choice, integer, non_negative, positive
from vf_drake.curves import CurveLine, PathCurve
from vf_drake.errors import ScenarioError
from vf_drake.fixtures.base import REPRESENTATIONS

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
    remaining = curve.length - float(curve.arc_length(c.parameter))
    if stop_distance > 0:
        scale = min(max(remaining / stop_distance, 0.0), 1.0)
    else:
        scale = float(remaining > 0)
    return speed * scale * c.tangent


def CheckStartOnPath(curve: PathCurve, p_WT, *, field: str, fix: str, digits: int) -> None:
    """Raises ``ScenarioError`` on ``field`` if the tip at ``p_WT`` (m) starts more than
    :data:`MAX_START_DISTANCE` from the path; ``fix`` says what to move (e.g. "the phantom"),
    and the message gives the tip's position rounded to ``digits``."""
    start = float(curve.distances(p_WT)[0])
    if start > MAX_START_DISTANCE:
        where = (np.round(p_WT, digits) + 0.0).tolist()  # + 0.0: no -0.0
        raise ScenarioError(
            f"field '{field}': the tool tip starts {start * 1e3:.3g} mm from the path (at most "
            f"{MAX_START_DISTANCE * 1e3:g} mm); move {fix} so that the path starts at the tip, "
            f"{where} m in world"
        )
