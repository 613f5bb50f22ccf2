"""A fixture's capture distance: it pulls the frame back on its own only from nearby.

Farther out (a plane's normal flipped, a point typed in mm) the robot moves only with the
user's input, and the error may still not grow.
"""

import logging
import math

import numpy as np
import pytest

from vf_drake import (
    FollowInput,
    MaintainDirection,
    RotateAroundLine,
    StayAbovePlane,
    StayOnPoint,
    VirtualFixtureProblem,
)
from vf_drake.fixtures.base import DEFAULT_CAPTURE
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario

from mixed_arm import Q0

H = 1e-3
STILL = np.zeros(6)


def _tip_motion(problem, dq):
    """How far the tip moves (m) with the step dq, and its twist's angle (rad)."""
    k = problem.FrameKinematics(Q0, "tip")
    V = k.J_WF @ dq
    return float(np.linalg.norm(V[3:])), float(np.linalg.norm(V[:3]))


def _offset_point(tip_kinematics, distance):
    return tip_kinematics.p_WF + np.array([distance, 0.0, 0.0])


def _below_plane(tip_kinematics, depth):
    """A plane ``depth`` (m) above the tip, free side up: the tip starts below it."""
    return tip_kinematics.p_WF + np.array([0.0, 0.0, depth]), [0.0, 0.0, 1.0]


def _tilted(tip_kinematics, angle):
    """The tip's axis turned by ``angle`` (rad) about an axis ⊥ to it."""
    axis = tip_kinematics.axis_W
    other = np.cross(axis, [1.0, 0.0, 0.0])
    other /= np.linalg.norm(other)
    return math.cos(angle) * axis + math.sin(angle) * other


CONE = math.radians(15.0)
CASES = {
    "point": lambda tip, k, off, **kw: StayOnPoint(
        "f", tip, _offset_point(k, off), tolerance=1e-4, **kw
    ),
    "plane": lambda tip, k, off, **kw: StayAbovePlane("f", tip, *_below_plane(k, off), **kw),
    "direction": lambda tip, k, off, **kw: MaintainDirection(
        "f", tip, _tilted(k, off), tolerance=math.radians(0.2), **kw
    ),
    "cone": lambda tip, k, off, **kw: RotateAroundLine(  # a 15° cone, the axis off it
        "f", tip, _tilted(k, off + CONE), angle=CONE, tolerance=math.radians(0.2), **kw
    ),
}
#: (near, far) starting errors of each case: inside and beyond the default capture distance.
OFFSETS = {
    "point": (1.5e-3, 10e-3),
    "plane": (1.5e-3, 10e-3),
    "direction": (math.radians(3.0), math.radians(30.0)),
    "cone": (math.radians(3.0), math.radians(30.0)),
}


@pytest.mark.parametrize("case", CASES)
def test_a_fixture_pulls_the_frame_back_on_its_own_only_from_within_its_capture(
    arm, tip, tip_kinematics, case
):
    near, far = OFFSETS[case]
    angular = case in ("direction", "cone")
    for offset, moves in ((near, True), (far, False)):
        fixture = CASES[case](tip, tip_kinematics, offset)
        problem = VirtualFixtureProblem(arm, [fixture])
        report = problem.Solve(Q0, STILL, H).report
        assert report.moves, report.message
        linear, rotation = _tip_motion(problem, report.dq)
        motion = rotation if angular else linear
        speed = fixture.correction_speed * H
        if moves:  # pulled back at the correction speed
            assert motion == pytest.approx(speed, rel=0.05), (offset, motion)
        else:  # nobody moves it
            assert motion < 1e-3 * speed, (offset, motion)


@pytest.mark.parametrize("case", CASES)
def test_beyond_its_capture_the_user_brings_the_frame_in_and_cannot_take_it_farther(
    arm, tip, tip_kinematics, case
):
    fixture = CASES[case](tip, tip_kinematics, OFFSETS[case][1])
    problem = VirtualFixtureProblem(arm, [fixture])
    start = fixture.violation(fixture.error(problem.FrameKinematics(Q0, "tip")))
    # Toward the fixture and away from it: the direction that shrinks the error, found by
    # stepping along the rows' own correction (the fixture's error gradient).
    rows = fixture.compute_rows(problem.FrameKinematics(Q0, "tip"), STILL, H)
    toward = -np.linalg.pinv(rows.bound_matrix) @ rows.bound_offset
    k = problem.FrameKinematics(Q0, "tip")
    V = k.J_WF @ toward
    angular = case in ("direction", "cone")
    V = np.r_[V[:3], 0, 0, 0] if angular else np.r_[0, 0, 0, V[3:]]
    V *= (0.1 if angular else 0.005) / np.linalg.norm(V)
    after = {}
    for sign in (1.0, -1.0):
        report = problem.Solve(Q0, sign * V, H).report
        assert report.moves, report.message
        k_after = problem.FrameKinematics(Q0 + report.dq, "tip")
        after[sign] = fixture.violation(fixture.error(k_after))
    assert after[1.0] < start - 1e-6  # the user's push in is followed
    assert after[-1.0] <= start + 1e-7  # the push out is not


@pytest.mark.parametrize("case", CASES)
def test_an_infinite_capture_pulls_from_anywhere(arm, tip, tip_kinematics, case):
    fixture = CASES[case](tip, tip_kinematics, OFFSETS[case][1], capture_distance=math.inf)
    problem = VirtualFixtureProblem(arm, [fixture])
    report = problem.Solve(Q0, STILL, H).report
    linear, rotation = _tip_motion(problem, report.dq)
    motion = rotation if case in ("direction", "cone") else linear
    assert motion == pytest.approx(fixture.correction_speed * H, rel=0.05)


def test_the_default_capture_is_2_mm_or_5_degrees(tip, tip_kinematics):
    assert DEFAULT_CAPTURE == {"translation": 2e-3, "rotation": pytest.approx(math.radians(5))}
    point = StayOnPoint("p", tip, tip_kinematics.p_WF)
    assert point.capture_distance == 2e-3
    with pytest.raises(Exception, match="capture_distance must be ≥ 0"):
        StayOnPoint("p", tip, tip_kinematics.p_WF, capture_distance=-1.0)


@pytest.mark.parametrize("offset, warned", [(0.010, True), (0.001, False)])
def test_a_scenario_fixture_that_starts_beyond_its_capture_is_warned_of(
    tmp_path, caplog, offset, warned
):
    path = tmp_path / "far.yaml"
    path.write_text(
        "task_frames: [{name: tip, frame: tool_tip}]\n"
        "task: !FixtureListTask {fixtures: [{type: StayOnPoint, name: p, frame: tip, "
        f"relative_to: tool_tip, point: [{offset}, 0, 0]}}, "
        # The rotation followed: no warning of an input part the tool does not follow.
        "{type: FollowInput, name: turn, frame: tip, components: rotation}]}\n"
    )
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        RunScenario(LoadScenario(path, duration=0.002), progress=False)
    messages = [r.getMessage() for r in caplog.records if r.name == "vf_drake"]
    if not warned:
        assert messages == []
        return
    assert messages == [
        f"fixture 'p' starts {offset * 1e3 - 0.1:.4g} mm outside its "
        "tolerance, beyond its capture distance (2 mm): it will not pull the tool in on its "
        "own, only keep the error from growing while the user brings the tool in (a sign or a "
        "unit wrong in its target?)"
    ]


def test_a_python_fixture_that_starts_beyond_its_capture_is_warned_of_at_initialization(
    arm, tip, tip_kinematics, caplog
):
    """The same warning for a controller built in Python, in a Diagram of one's own."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from vf_drake import VirtualFixtureController

    far = StayOnPoint("far", tip, _offset_point(tip_kinematics, 0.01), tolerance=1e-4)
    builder = DiagramBuilder()
    turn = FollowInput("turn", tip, components="rotation")  # the hand turns the tool
    controller = builder.AddSystem(VirtualFixtureController(arm, [far, turn], control_period=H))
    n = arm.num_positions()
    state = builder.AddSystem(ConstantVectorSource(np.r_[Q0, np.zeros(n)]))
    user = builder.AddSystem(ConstantVectorSource(STILL))
    builder.Connect(state.get_output_port(), controller.GetInputPort("robot_state"))
    builder.Connect(user.get_output_port(), controller.GetInputPort("user_input"))
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        Simulator(builder.Build()).Initialize()
    messages = [r.getMessage() for r in caplog.records if r.name == "vf_drake"]
    assert messages == [
        "fixture 'far' starts 9.9 mm outside its tolerance, beyond its capture distance (2 mm): "
        "it will not pull the tool in on its own, only keep the error from growing while the "
        "user brings the tool in (a sign or a unit wrong in its target?)"
    ]
