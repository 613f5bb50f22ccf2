"""Contract tests looped over every fixture and representation, on the mixed arm.

Each case builds a fixture whose target sits at a chosen signed offset from the tip at Q0, so
the same code can start inside the fixture (offset < ε) or outside it (offset ≫ ε).
"""

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix

from vf_drake import (
    FixtureError,
    FollowInput,
    Line,
    MaintainDirection,
    MoveAlongLine,
    PassThroughPoint,
    RotateAroundLine,
    Status,
    StayAbovePlane,
    StayOnPoint,
    TaskFrame,
    VirtualFixtureProblem,
)
from vf_drake.polyhedra import facets_for

from mixed_arm import Q0

H = 1e-3  # control period (s)
EPS_P = 1e-4  # 0.1 mm
EPS_R = math.radians(0.2)


def rotate(v, axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return RotationMatrix(AngleAxis(angle, axis)).matrix() @ v


def perpendicular(v):
    w = np.cross(v, [0.3, 0.5, 0.8])
    return w / np.linalg.norm(w)


# Each builder: (tip frame, tip kinematics, offset, **kw) -> fixture whose error is ~offset.
def stay_on_point(frame, k, offset, **kw):
    return StayOnPoint(
        "vf1", frame, k.p_WF + offset * perpendicular(k.axis_W), tolerance=EPS_P, **kw
    )


def maintain_direction(frame, k, offset, **kw):
    direction = rotate(k.axis_W, perpendicular(k.axis_W), offset)
    return MaintainDirection("vf2", frame, direction, tolerance=EPS_R, **kw)


LINE_DIRECTION = np.array([0.6, -0.8, 0.0])


def move_along_line(frame, k, offset, **kw):
    away = np.cross(LINE_DIRECTION, [0, 0, 1.0])
    line = Line(k.p_WF + offset * away, LINE_DIRECTION)
    return MoveAlongLine("vf3", frame, line, tolerance=EPS_P, **kw)


def rotate_around_line(frame, k, offset, *, angle=math.pi / 2, **kw):
    # d̂ at angle (γ − offset) from l̂, so that φ = ∠(l̂, d̂) − γ = −offset.
    d = rotate(k.axis_W, perpendicular(k.axis_W), angle - offset)
    return RotateAroundLine("vf4", frame, d, angle=angle, tolerance=EPS_R, **kw)


def stay_above_plane(frame, k, offset, **kw):
    normal = np.array([0.0, 0.6, 0.8])
    # offset > 0 puts the tip below the plane by that much (outside); offset ≤ 0 above it.
    return StayAbovePlane("vf5", frame, k.p_WF + offset * normal, normal, **kw)


def on_plane(frame, k, offset, **kw):
    normal = np.array([0.0, 0.6, 0.8])
    point = k.p_WF - (0.5 * EPS_P - offset) * normal
    return StayAbovePlane("vf5_on", frame, point, normal, on_plane_tolerance=EPS_P, **kw)


def pass_through_point(frame, k, offset, **kw):
    # The port 50 mm up the shaft from the tip, ``offset`` off the axis.
    port = k.p_WF - 0.05 * k.axis_W + offset * perpendicular(k.axis_W)
    return PassThroughPoint("port", frame, port, tolerance=EPS_P, **kw)


# (id, builder, kwargs, inside offset, outside offset, tolerance)
CASES = [
    ("vf1-exact", stay_on_point, {}, 0.5 * EPS_P, 20 * EPS_P, EPS_P),
    ("vf1-poly", stay_on_point, {"representation": "polyhedral"}, 0.5 * EPS_P, 20 * EPS_P, EPS_P),
    ("vf2-exact", maintain_direction, {}, 0.5 * EPS_R, 20 * EPS_R, EPS_R),
    (
        "vf2-poly",
        maintain_direction,
        {"representation": "polyhedral"},
        0.5 * EPS_R,
        20 * EPS_R,
        EPS_R,
    ),
    (
        "vf2-paper",
        maintain_direction,
        {"representation": "polyhedral", "hold_roll": True},
        0.5 * EPS_R,
        20 * EPS_R,
        EPS_R,
    ),
    ("vf3-exact", move_along_line, {}, 0.5 * EPS_P, 20 * EPS_P, EPS_P),
    (
        "vf3-poly",
        move_along_line,
        {"representation": "polyhedral"},
        0.5 * EPS_P,
        20 * EPS_P,
        EPS_P,
    ),
    ("vf4", rotate_around_line, {}, 0.5 * EPS_R, 20 * EPS_R, EPS_R),
    (
        "vf4-cone15",
        rotate_around_line,
        {"angle": math.radians(15)},
        0.5 * EPS_R,
        20 * EPS_R,
        EPS_R,
    ),
    (
        "vf4-paper",
        rotate_around_line,
        {"representation": "polyhedral", "hold_roll": True},
        0.5 * EPS_R,
        20 * EPS_R,
        EPS_R,
    ),
    ("vf5", stay_above_plane, {}, -0.5 * EPS_P, 20 * EPS_P, 0.0),
    ("vf5-on-plane", on_plane, {}, 0.0, 20 * EPS_P, EPS_P),
    ("port-exact", pass_through_point, {}, 0.5 * EPS_P, 20 * EPS_P, EPS_P),
    (
        "port-poly",
        pass_through_point,
        {"representation": "polyhedral"},
        0.5 * EPS_P,
        20 * EPS_P,
        EPS_P,
    ),
]
IDS = [c[0] for c in CASES]


def random_inputs(seed, count=4, speed=0.004, angular=0.05):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        V = np.concatenate((rng.normal(size=3), rng.normal(size=3)))
        V[:3] *= angular / np.linalg.norm(V[:3])
        V[3:] *= speed / np.linalg.norm(V[3:])
        yield V


def bounded_error_after(fixture, problem, q, dq):
    """The bounded error vector e = C Δq + d of the tick's linearisation."""
    k = problem.FrameKinematics(q, fixture.frame.name)
    rows = fixture.compute_rows(k, np.zeros(6), H)
    return rows.bound_matrix @ dq + rows.bound_offset


def assert_inside(fixture, e, tol=1e-6):
    if fixture.bound_kind == "interval":
        lo, hi = fixture.interval()
        assert np.all(e >= lo - tol) and np.all(e <= hi + tol), (e, lo, hi)
    elif fixture.representation == "exact" or fixture.bound_dimension == 1:
        assert np.linalg.norm(e) <= fixture.tolerance + tol, (np.linalg.norm(e), fixture.tolerance)
    else:
        F = facets_for(fixture.bound_dimension, fixture.facets)
        assert np.max(F @ e) <= fixture.tolerance + tol, (np.max(F @ e), fixture.tolerance)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_bound_holds_after_one_tick_from_inside(arm, tip, tip_kinematics, case):
    _, build, kw, inside, _, _ = case
    fixture = build(tip, tip_kinematics, inside, **kw)
    problem = VirtualFixtureProblem(arm, [fixture, FollowInput("user", tip, weight=0.01)])
    for V in random_inputs(1):
        result = problem.Solve(Q0, V, H)
        assert result.report.status == Status.OK, result.report.message
        e = bounded_error_after(fixture, problem, Q0, result.report.dq)
        assert_inside(fixture, e)
        # The true (nonlinear) error after the step is within ε up to second order.
        k_after = problem.FrameKinematics(Q0 + result.report.dq, "tip")
        assert fixture.violation(fixture.error(k_after)) < 1e-6


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_error_depends_on_the_kinematics_alone(tip, tip_kinematics, case):
    # The problem reads a goal's error from its fixture's rows, whatever the input and period.
    _, build, kw, _, outside, _ = case
    fixture = build(tip, tip_kinematics, outside, **kw)
    expected = fixture.error(tip_kinematics)
    assert expected != 0.0
    for V, period in zip(random_inputs(3), (1e-3, 0.01, 0.04, 1.0)):
        rows = fixture.compute_rows(tip_kinematics, V, period)
        assert rows.error == expected


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_error_never_grows_from_outside_and_is_absorbed(arm, tip, tip_kinematics, case):
    _, build, kw, _, outside, tolerance = case
    fixture = build(tip, tip_kinematics, outside, **kw)
    problem = VirtualFixtureProblem(arm, [fixture])
    q = Q0.copy()
    start = fixture.violation(fixture.error(problem.FrameKinematics(q, "tip")))
    assert start > 10 * max(tolerance, 1e-5)
    previous = start
    for V in random_inputs(2, count=400):
        result = problem.Solve(q, V, H)
        assert result.report.status == Status.OK, result.report.message
        q = q + result.report.dq
        now = fixture.violation(fixture.error(problem.FrameKinematics(q, "tip")))
        assert now <= previous + 1e-8  # the bound: never further out
        previous = now
    assert previous == pytest.approx(0.0, abs=1e-7)  # the objective brought it back


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_strict_fixture_out_of_reach_holds_and_names_itself(arm, tip, tip_kinematics, case):
    _, build, kw, _, outside, _ = case
    fixture = build(tip, tip_kinematics, 50 * outside, recovery="strict", **kw)
    problem = VirtualFixtureProblem(arm, [fixture])
    result = problem.Solve(Q0, np.zeros(6), H)
    assert result.report.status == Status.INFEASIBLE
    assert result.report.fixtures == (fixture.name,)
    np.testing.assert_array_equal(result.report.dq, 0.0)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_strict_fixture_just_outside_is_absorbed_in_one_tick(arm, tip, tip_kinematics, case):
    _, build, kw, _inside, _, tolerance = case
    just_outside = 1.3 * tolerance if tolerance > 0 else 0.5 * EPS_P
    fixture = build(tip, tip_kinematics, just_outside, recovery="strict", **kw)
    fixture.correction_speed = 10.0  # let the objective ask for the whole way back
    problem = VirtualFixtureProblem(arm, [fixture])
    result = problem.Solve(Q0, np.zeros(6), H)
    assert result.report.status == Status.OK, result.report.message
    assert_inside(fixture, bounded_error_after(fixture, problem, Q0, result.report.dq))


def _free_motion(fixture, k, tip_motion):
    """The component of the tip's motion J Δq along the fixture's free direction."""
    if isinstance(fixture, MoveAlongLine):
        return tip_motion[3:] @ fixture.line.direction_W
    if isinstance(fixture, RotateAroundLine):
        return tip_motion[:3] @ fixture.direction_W
    if isinstance(fixture, MaintainDirection):
        return tip_motion[:3] @ k.axis_W
    if isinstance(fixture, StayAbovePlane):
        return tip_motion[3:] @ perpendicular(fixture.normal_W)
    if isinstance(fixture, PassThroughPoint):  # sliding the shaft through the port
        return tip_motion[3:] @ k.axis_W
    return tip_motion[:3] @ perpendicular(k.axis_W)  # StayOnPoint: rotations are free


def _free_input(fixture, k, magnitude):
    V = np.zeros(6)
    if isinstance(fixture, MoveAlongLine):
        V[3:] = magnitude * fixture.line.direction_W
    elif isinstance(fixture, RotateAroundLine):
        V[:3] = 20 * magnitude * fixture.direction_W
    elif isinstance(fixture, MaintainDirection):
        V[:3] = 20 * magnitude * k.axis_W
    elif isinstance(fixture, StayAbovePlane):
        V[3:] = magnitude * perpendicular(fixture.normal_W)
    elif isinstance(fixture, PassThroughPoint):
        V[3:] = magnitude * k.axis_W
    else:
        V[:3] = 20 * magnitude * perpendicular(k.axis_W)
    return V


@pytest.mark.parametrize("case", [c for c in CASES if "paper" not in c[0]], ids=lambda c: c[0])
def test_motion_along_free_directions_is_proportional_to_input(arm, tip, tip_kinematics, case):
    _, build, kw, _, _, _ = case
    fixture = build(tip, tip_kinematics, 0.0, **kw)
    extra = [FollowInput("rotate", tip, components="rotation")]
    problem = VirtualFixtureProblem(
        arm, [fixture, *extra] if isinstance(fixture, StayOnPoint) else [fixture]
    )
    k = tip_kinematics
    moved = []
    for magnitude in (0.002, 0.004):
        V = _free_input(fixture, k, magnitude)
        result = problem.Solve(Q0, V, H)
        assert result.report.status == Status.OK
        moved.append(_free_motion(fixture, k, k.J_WF @ result.report.dq))
        expected = _free_motion(fixture, k, V * H)
        assert moved[-1] == pytest.approx(expected, rel=0.02)
    assert moved[1] == pytest.approx(2 * moved[0], rel=0.01)


def follow_input(components):
    """A CASES-style builder of a FollowInput on ``components`` (the offset is unused)."""
    return lambda frame, k, offset, **kw: FollowInput("hand", frame, components=components, **kw)


#: FollowInput on each choice of components, as CASES' first four entries.
FOLLOW_CASES = [
    (f"follow-{c}", follow_input(c), {}, 0.0) for c in ("all", "rotation", "translation")
]
#: The input's parts, by the components of [ω; v] they hold.
INPUT_PARTS = {"rotation": range(0, 3), "translation": range(3, 6)}


def _parts_moving_the_target(fixture, k) -> set:
    """The input parts one of whose unit components (1 rad/s, 1 m/s) moves the fixture's
    objective target at ``k``."""
    still = fixture.compute_rows(k, np.zeros(6), H).objective_target
    moved = set()
    for part, components in INPUT_PARTS.items():
        for i in components:
            target = fixture.compute_rows(k, np.eye(6)[i], H).objective_target
            if not np.allclose(target, still, rtol=0.0, atol=1e-12):
                moved.add(part)
    return moved


@pytest.mark.parametrize("case", CASES + FOLLOW_CASES, ids=lambda c: c[0])
def test_a_fixture_declares_the_input_parts_its_target_follows(tip, tip_kinematics, case):
    """followed_input(), which the problem's build-time warning reads, is what the target
    does: no undeclared part moves it, and each declared one does in some state (beyond its
    capture or ``bounded_nominal="follow"`` for a bounded direction)."""
    _, build, kw, inside = case[:4]
    moved = set()
    for nominal in ("correct", "follow"):
        fixture = build(tip, tip_kinematics, inside, bounded_nominal=nominal, **kw)
        moved |= _parts_moving_the_target(fixture, tip_kinematics)
    assert moved == set(fixture.followed_input())


def test_a_planes_band_names_on_plane_tolerance(tip):
    """It had been reported as "tolerance", an argument StayAbovePlane does not take."""
    message = r"^fixture 'pl': on_plane_tolerance must be ≥ 0; got -1.0$"
    with pytest.raises(FixtureError, match=message):
        StayAbovePlane("pl", tip, [0, 0, 0], [0, 0, 1], on_plane_tolerance=-1)
    with pytest.raises(FixtureError, match=r"on_plane_tolerance must be a number; got '1'"):
        StayAbovePlane("pl", tip, [0, 0, 0], [0, 0, 1], on_plane_tolerance="1")


def test_fixture_parameters_are_validated(tip):
    with pytest.raises(FixtureError, match="tolerance must be ≥ 0"):
        StayOnPoint("p", tip, [0, 0, 0], tolerance=-1)
    with pytest.raises(FixtureError, match="representation must be 'exact' or 'polyhedral'"):
        StayOnPoint("p", tip, [0, 0, 0], representation="cubes")
    with pytest.raises(FixtureError, match=r"point_W must be 3 finite numbers"):
        StayOnPoint("p", tip, [0, np.nan, 0])
    with pytest.raises(
        FixtureError, match=r"point_W must be 3 finite numbers of magnitude ≤ 1e\+06"
    ):
        StayAbovePlane("floor", tip, [0, 1e308, 0], [0, 0, 1])  # finite, but its norm overflows
    with pytest.raises(FixtureError, match=r"point_W must be 3 finite numbers .*; got abc"):
        StayOnPoint("p", tip, "abc")
    with pytest.raises(FixtureError, match=r"angle must be in \(0, π\)"):
        RotateAroundLine("c", tip, [0, 0, 1], angle=0.0)
    with pytest.raises(FixtureError, match="direction_W must be a finite, non-zero vector"):
        MaintainDirection("d", tip, [0, 0, 0])
    with pytest.raises(FixtureError, match="weight must be > 0"):
        StayOnPoint("p", tip, [0, 0, 0], weight=0)
    with pytest.raises(FixtureError, match="recovery must be 'approach' or 'strict'"):
        StayOnPoint("p", tip, [0, 0, 0], recovery="sometimes")
    # Finite but absurd: a weight of 1e300 had made every tick's solve fail.
    with pytest.raises(FixtureError, match=r"weight must be ≤ 1e\+06; got 1e\+300"):
        StayOnPoint("p", tip, [0, 0, 0], weight=1e300)
    with pytest.raises(FixtureError, match=r"correction_speed must be ≤ 1e\+06"):
        StayOnPoint("p", tip, [0, 0, 0], correction_speed=1e7)
    # An angle's error is at most π: a larger tolerance voids the fixture.
    with pytest.raises(FixtureError, match=r"tolerance must be ≤ 3.14159; got 5"):
        MaintainDirection("d", tip, [0, 0, 1], tolerance=5.0)
    assert StayOnPoint("p", tip, [0, 0, 0], capture_distance=math.inf).capture_distance == math.inf


@pytest.mark.parametrize(
    "make, message",
    [
        # float() takes True as 1 (a 1 m ball) and "0.001" as a number.
        (lambda tip: StayOnPoint("p", tip, [0, 0, 0], tolerance=True), "fixture 'p': tolerance"),
        (lambda tip: StayOnPoint("p", tip, [0, 0, 0], weight="2"), "fixture 'p': weight"),
        (lambda tip: RotateAroundLine("c", tip, [0, 0, 1], angle="0.5"), "fixture 'c': angle"),
        # Documented 3-vectors: a 2-vector had failed at the first Solve, in numpy's matmul.
        (lambda tip: Line([0, 0, 0.29], [0, 1]), "a line's direction must be 3 finite numbers"),
        (lambda tip: TaskFrame("t", "tool_tip", axis_F=(0, 1)), "TaskFrame 't' axis_F must be 3"),
        (lambda tip: TaskFrame("t", 5), "TaskFrame 't': parent_frame must be a frame's name"),
        (lambda tip: TaskFrame("t", "tool", X_PF=[0, 0, 1]), "X_PF must be a RigidTransform"),
        (lambda tip: TaskFrame("t", "tool", model_instance=3), "model_instance must be a model"),
        # Cast, its imaginary part dropped with only a ComplexWarning.
        (
            lambda tip: StayOnPoint("p", tip, np.array([0.01j, 0, 0])),
            "point_W must be 3 finite numbers",
        ),
    ],
    ids=[
        "bool",
        "string",
        "angle_string",
        "line_2d",
        "axis_2d",
        "parent",
        "pose",
        "instance",
        "complex_point",
    ],
)
def test_a_number_or_vector_of_the_wrong_kind_is_refused_when_made(tip, make, message):
    with pytest.raises(FixtureError, match=message):
        make(tip)


@pytest.mark.parametrize(
    "make, message",
    [
        (
            lambda tip: RotateAroundLine("c", tip, [0, 0, 1], angle="wide"),
            "angle must be a number",
        ),
        (lambda tip: RotateAroundLine("c", tip, [0, 0, 1], angle=[0.3]), "angle must be a number"),
        (
            lambda tip: MaintainDirection("d", tip, [0, 0, 1], hold_roll=np.ones(3)),
            "hold_roll must be True or False; got array",
        ),
        (
            lambda tip: RotateAroundLine("c", tip, [0, 0, 1], hold_roll="no"),
            "hold_roll must be True or False; got 'no'",  # bool("no") is True
        ),
        (lambda tip: FollowInput("f", tip, components=["all"]), "components must be 'all'"),
        (
            lambda tip: MoveAlongLine("l", tip, 3.2),
            "line must be a Line, a \\(point, direction\\)",
        ),
    ],
    ids=[
        "angle_string",
        "angle_list",
        "hold_roll_array",
        "hold_roll_string",
        "components_list",
        "line_number",
    ],
)
def test_arguments_of_the_wrong_type_name_the_fixture_and_the_argument(tip, make, message):
    # Not a TypeError or ValueError from deep inside (an array's truth value, a dict lookup).
    with pytest.raises(FixtureError, match=f"^fixture '[a-z]': {message}"):
        make(tip)


def test_a_line_may_be_given_as_a_point_and_a_direction(tip):
    fixture = MoveAlongLine("l", tip, ([0.1, 0.0, 0.3], [0.0, 0.0, 2.0]))
    np.testing.assert_allclose(fixture.line.direction_W, [0, 0, 1])


def test_a_planes_error_size_is_the_depth_below_it_or_on_it_the_distance():
    frame = TaskFrame("tip", "tool_tip")
    heights = np.array([0.4, 0.0, -2e-3])  # above, on, below (m)
    half_space = StayAbovePlane("floor", frame, [0, 0, 0], [0, 0, 1])
    np.testing.assert_array_equal(half_space.error_size(heights), [0.0, 0.0, 2e-3])
    band = StayAbovePlane("band", frame, [0, 0, 0], [0, 0, 1], on_plane_tolerance=1e-3)
    np.testing.assert_array_equal(band.error_size(heights), [0.4, 0.0, 2e-3])
    on_point = StayOnPoint("pivot", frame, [0, 0, 0])
    np.testing.assert_array_equal(on_point.error_size(-heights), np.abs(heights))


@pytest.mark.parametrize(
    "facets, message",
    [
        (2, "a 3-D .sphere. bound takes facets = .n, m."),
        ((1, 1), "the paper's sphere polyhedron with n=1, m=1 is unbounded"),
    ],
)
def test_polyhedral_facets_are_checked_when_the_fixture_is_made(facets, message):
    frame = TaskFrame("tip", "tool_tip")
    with pytest.raises(FixtureError, match=f"fixture 'p': {message}"):
        StayOnPoint("p", frame, [0, 0, 0], representation="polyhedral", facets=facets)
    # A 1-D bound is an interval in either representation: its facets are not used.
    StayAbovePlane("floor", frame, [0, 0, 0], [0, 0, 1], representation="polyhedral", facets=2)


def test_an_approach_time_is_for_interval_bounds_and_not_negative():
    frame = TaskFrame("tip", "tool_tip")
    with pytest.raises(FixtureError, match="approach_time applies to interval bounds"):
        StayOnPoint("p", frame, [0, 0, 0], approach_time=0.01)
    with pytest.raises(FixtureError, match="fixture 'floor': approach_time must be ≥ 0"):
        StayAbovePlane("floor", frame, [0, 0, 0], [0, 0, 1], approach_time=-0.01)
    floor = StayAbovePlane("floor", frame, [0, 0, 0], [0, 0, 1], approach_time=0.01)
    # h/τ = 0.1 of the gap a step: 1 mm above, the step may go down to 0.9 mm.
    assert floor.approach_limits(0.0, math.inf, 1e-3, 1e-3) == pytest.approx((0.9e-3, math.inf))
    assert floor.approach_limits(0.0, math.inf, -1e-3, 1e-3) == (0.0, math.inf)  # outside
    assert floor.approach_limits(0.0, math.inf, 1e-3, 0.02) == (0.0, math.inf)  # h ≥ τ


@pytest.mark.parametrize("case", CASES + FOLLOW_CASES, ids=lambda c: c[0])
@pytest.mark.parametrize("capture", [0.0, 1e-3, math.inf])
def test_the_capture_interval_is_the_errors_within_the_capture(tip, tip_kinematics, case, capture):
    """capture_interval(), the controller's one-comparison test, agrees with violation()."""
    _, build, kw, inside = case[:4]
    fixture = build(tip, tip_kinematics, inside, capture_distance=capture, **kw)
    lo, hi = fixture.capture_interval()
    reach = fixture.tolerance + (capture if math.isfinite(capture) else 1.0)
    for error in np.linspace(-3 * reach, 3 * reach, 60):  # never exactly on a boundary
        within = fixture.violation(error) <= fixture.capture_distance
        assert (lo <= error <= hi) == within, error
