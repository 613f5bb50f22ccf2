"""The problem's build-time check of the parts of the user's input no fixture's objective
follows."""

import logging

import numpy as np
import pytest

from vf_drake import (
    FollowInput,
    MaintainDirection,
    StayOnPoint,
    TaskFrame,
    VirtualFixtureProblem,
)
from vf_drake.diagram import BuildSimulation
from vf_drake.problem import Phase
from vf_drake.scenario import LoadScenarioText

from mixed_arm import Q0, make_two_mixed_arms

H = 1e-3
#: The reviewer's push: 5 mm/s down, [ω; v] (rad/s, m/s).
PUSH_DOWN = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, -0.005]
TRANSLATION_DROPPED = (
    "the input's translation along x, y, z moves no fixture's objective: the tool will not "
    "follow it; add a FollowInput fixture on '{}' (components: translation)"
)


def warnings_of(caplog) -> list[str]:
    """The messages of the vf_drake warnings caplog recorded."""
    return [
        r.getMessage()
        for r in caplog.records
        if r.name == "vf_drake" and r.levelno == logging.WARNING
    ]


def tip_motion(problem, V) -> np.ndarray:
    """The tip's translation (m) in the step of one tick at Q0 for the input V, shape (3,)."""
    dq = problem.Solve(Q0, V, H).report.dq
    return problem.FrameKinematics(Q0, "tip").J_WF[3:] @ dq


def test_an_axis_alone_drops_the_translation_and_says_so_once(arm, tip, tip_kinematics, caplog):
    """The reviewer's case: only a MaintainDirection; the push moves nothing, and the build
    says why, once, however many ticks follow."""
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        problem = VirtualFixtureProblem(
            arm, [MaintainDirection("axis", tip, tip_kinematics.axis_W)]
        )
        motion = tip_motion(problem, PUSH_DOWN)
    assert warnings_of(caplog) == [TRANSLATION_DROPPED.format("tip")]
    assert problem.unfollowed_input == ("translation",)
    np.testing.assert_allclose(motion, 0.0, atol=1e-15)  # what the warning warns of


def test_a_follow_input_on_the_translation_silences_it_and_the_tip_moves(
    arm, tip, tip_kinematics, caplog
):
    fixtures = [
        MaintainDirection("axis", tip, tip_kinematics.axis_W),
        FollowInput("free", tip, components="translation"),
    ]
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        problem = VirtualFixtureProblem(arm, fixtures)
    assert warnings_of(caplog) == []
    assert problem.unfollowed_input == ()
    np.testing.assert_allclose(tip_motion(problem, PUSH_DOWN), PUSH_DOWN[3:] * H, atol=1e-8)


def test_the_parts_a_follow_input_leaves_out_are_left_on_purpose(arm, tip, caplog):
    """A push along the translation alone (the anatomy notebook's, onto a plate): its
    FollowInput chose the parts the hand moves, and the rotation is not warned of."""
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        problem = VirtualFixtureProblem(arm, [FollowInput("push", tip, components="translation")])
    assert problem.unfollowed_input == ("rotation",)
    assert warnings_of(caplog) == []


def test_a_part_one_phase_holds_on_purpose_is_no_warning_while_another_follows_it(
    arm, tip, tip_kinematics, caplog
):
    """As path following's hold at the end: a point held, the rotation in no objective there."""
    follow = Phase("follow", [FollowInput("hand", tip)])
    hold = Phase("hold", [StayOnPoint("end", tip, tip_kinematics.p_WF)])
    axis = Phase("axis", [MaintainDirection("axis", tip, tip_kinematics.axis_W)])
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        assert VirtualFixtureProblem(arm, phases=[follow, hold]).unfollowed_input == ()
        assert warnings_of(caplog) == []
        # Translation in neither phase: the tool never follows it.
        assert VirtualFixtureProblem(arm, phases=[axis, axis]).unfollowed_input == ("translation",)
    assert warnings_of(caplog) == [TRANSLATION_DROPPED.format("tip")]


def test_a_fixture_on_a_frame_the_input_does_not_move_follows_none_of_it(caplog):
    """A FollowInput on a second arm's tool gets no input (its desired twist is zero)."""
    plant = make_two_mixed_arms()
    left, right = TaskFrame("left_tip", "left::tool"), TaskFrame("right_tip", "right::tool")
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        problem = VirtualFixtureProblem(plant, [FollowInput("other", right)], command_frame=left)
    assert problem.unfollowed_input == ("rotation", "translation")
    assert warnings_of(caplog) == [
        "the input's rotation about x, y, z and translation along x, y, z move no fixture's "
        "objective: the tool will not follow them; add a FollowInput fixture on 'left_tip' "
        "(components: all)"
    ]


#: The reviewer's scenario (kc.yaml), the surgeon pushing the tip down toward a plate; %s: an
#: extra fixture.
PUSH_ONTO_PLATE = """
phantoms:
  plate:
    model: package://vf_drake/phantoms/flat_plate.sdf
    pose: {translation: [0.0, 0.0, 0.27]}
task_frames: [{name: tip, frame: tool_tip}]
task: !FixtureListTask
  fixtures:
    - {type: MaintainDirection, name: axis, frame: tip, tolerance_deg: 1}
    %s
  velocity: [0.0, 0, -0.005]
keep_clear:
  - {name: plate_clear, forbidden: [plate], min_distance: 0.002}
"""


@pytest.mark.parametrize(
    "extra, expected",
    [
        ("", [TRANSLATION_DROPPED.format("tip")]),
        ("- {type: FollowInput, name: free, frame: tip, components: translation}", []),
    ],
    ids=["axis-only", "with-follow-input"],
)
def test_a_scenario_file_is_checked_as_it_is_built(extra, expected, caplog):
    scenario = LoadScenarioText(PUSH_ONTO_PLATE % extra)
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        BuildSimulation(scenario)
    assert warnings_of(caplog) == expected
