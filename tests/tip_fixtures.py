"""Fixtures placed where the tool tip starts, for the core tests on the mixed arm."""

import numpy as np

from vf_drake import MoveAlongLine, StayOnPoint

#: The user's twist [ω; v] for :func:`line_along_x`: 4 mm/s along the line, 1 mm/s across it.
PUSH = np.r_[0, 0, 0, 0.004, 0.001, 0]


def point_at_tip(tip, k, **kw):
    """Returns a StayOnPoint 'pivot' on the tip frame, at the tip's position in ``k``."""
    return StayOnPoint("pivot", tip, k.p_WF, **kw)


def line_along_x(tip, k, **kw):
    """Returns a MoveAlongLine 'line' on the tip frame, through the tip in ``k`` along world x."""
    return MoveAlongLine("line", tip, ([*k.p_WF], [1.0, 0.0, 0.0]), **kw)
