"""The command frame: which task frames the user's input moves."""

import numpy as np
import pytest

from vf_drake import (
    FixtureError,
    FollowInput,
    MaintainDirection,
    Status,
    StayAbovePlane,
    TaskFrame,
    VirtualFixtureProblem,
)

from mixed_arm import Q0, make_two_mixed_arms

H = 1e-3


def test_a_second_robots_frame_is_not_driven_by_the_first_robots_input():
    """The user rolls and moves the left arm's tool; the right arm's fixtures (a free
    FollowInput, a plane, an axis kept, its roll free) get no input and hold it still. Its
    tip had been given the left tool's twist shifted to it, and rolled with it."""
    plant = make_two_mixed_arms()
    left, right = TaskFrame("left_tip", "left::tool"), TaskFrame("right_tip", "right::tool")
    q0 = np.concatenate((Q0, Q0))
    probe = VirtualFixtureProblem(plant, [FollowInput("hand", left), FollowInput("r", right)])
    tip_L = probe.FrameKinematics(q0, "left_tip")
    tip_R = probe.FrameKinematics(q0, "right_tip")
    problem = VirtualFixtureProblem(
        plant,
        [
            FollowInput("hand", left),
            FollowInput("other", right),
            StayAbovePlane("floor", right, tip_R.p_WF - [0, 0, 0.01], [0, 0, 1]),
            MaintainDirection("axis", right, tip_R.axis_W, tolerance=0.01),
        ],
    )
    V = np.r_[0.5 * tip_L.axis_W, 0.002, 0.0, 0.0]  # roll the left tool about its axis
    q = q0.copy()
    for _ in range(200):
        result = problem.Solve(q, V, H)
        assert result.report.status == Status.OK, result.report.message
        q = q + result.report.dq
    assert np.abs(q[:7] - q0[:7]).max() > 0.05  # the left arm rolled its tool
    np.testing.assert_allclose(q[7:], q0[7:], atol=1e-9)


def test_a_command_frame_that_is_not_a_task_frame_is_refused(arm, tip):
    """A frame's name had failed with "'str' object has no attribute 'name'"."""
    with pytest.raises(FixtureError, match=r"^command_frame must be a TaskFrame; got a str$"):
        VirtualFixtureProblem(arm, [FollowInput("hand", tip)], command_frame="tip")
