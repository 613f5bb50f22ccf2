"""PathCurve and its line sources: interpolation, tangents, arc length, closest points."""

import math

import numpy as np
import pytest
from pydrake.trajectories import BsplineTrajectory

from vf_drake import FixtureError
from vf_drake.curves import (
    CurveLine,
    PathCurve,
    ShiftedCurveLine,
    polyline_samples,
    turn_angles,
)

# The default path of the path-following task: 90° and 135° turns (m).
VERTICES = np.array(
    [[0, 0], [0.016, 0], [0.016, 0.012], [0.004, 0.012], [0.013, 0.021], [0, 0.021]]
)


@pytest.fixture(scope="module")
def curve():
    samples, _ = polyline_samples(VERTICES, 0.002)
    return PathCurve(samples + [0.01, -0.02, 0.29])


@pytest.fixture(scope="module")
def dense(curve):
    """A brute-force reference: the curve at 200 000 parameters."""
    u = np.linspace(curve.start, curve.end, 200_001)
    return u, curve.points(u)


def brute_force(dense, p):
    u, points = dense
    d = np.linalg.norm(points - p, axis=1)
    i = int(np.argmin(d))
    return u[i], d[i]


def test_polyline_samples_keep_every_vertex_and_spacing():
    samples, indices = polyline_samples(VERTICES, 0.002)
    np.testing.assert_allclose(samples[indices, :2], VERTICES)
    assert np.all(samples[:, 2] == 0)
    steps = np.linalg.norm(np.diff(samples, axis=0), axis=1)
    assert steps.max() <= 0.002 + 1e-12
    # 16/2 + 12/2 + 12/2 + ceil(12.73/2) + 13/2 parts, plus the first point.
    assert len(samples) == 1 + 8 + 6 + 6 + 7 + 7


def test_turn_angles():
    np.testing.assert_allclose(np.degrees(turn_angles(VERTICES)), [90, 90, 135, 135])


def test_curve_is_a_drake_bspline_that_interpolates_the_samples(curve):
    assert isinstance(curve.trajectory, BsplineTrajectory)
    assert curve.trajectory.basis().order() == 6  # 5th degree
    np.testing.assert_allclose(curve.points(curve.sample_parameters), curve.samples_W, atol=1e-12)


def test_tangent_is_the_unit_derivative(curve):
    for u in np.linspace(curve.start, curve.end, 37):
        h = 1e-7
        a, b = max(u - h, curve.start), min(u + h, curve.end)
        fd = (curve.point(b) - curve.point(a)) / (b - a)
        np.testing.assert_allclose(curve.tangent(u), fd / np.linalg.norm(fd), atol=1e-5)
        assert math.isclose(np.linalg.norm(curve.tangent(u)), 1.0)
    u = np.linspace(curve.start, curve.end, 11)
    np.testing.assert_allclose(curve.tangents(u), [curve.tangent(x) for x in u])
    # Along the straight middle of the first segment the tangent is +x.
    np.testing.assert_allclose(curve.tangent(0.008), [1, 0, 0], atol=0.02)


def test_a_straight_path_is_its_own_line():
    samples, _ = polyline_samples([[0.0, 0.0, 0.1], [0.03, 0.04, 0.1]], 0.005)
    line = PathCurve(samples)
    assert line.length == pytest.approx(0.05, rel=1e-12)
    np.testing.assert_allclose(line.tangents([0.0, 0.02, 0.05]), [[0.6, 0.8, 0]] * 3, atol=1e-12)
    c = line.closest(np.array([0.015, 0.02, 0.1]) + 0.002 * np.array([-0.8, 0.6, 0.0]))
    assert c.parameter == pytest.approx(0.025, abs=1e-12)
    assert c.distance == pytest.approx(0.002, rel=1e-9)


def test_arc_length_matches_a_fine_polyline(curve, dense):
    _, points = dense
    polyline = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    assert curve.length == pytest.approx(polyline, rel=1e-7)
    # The b-spline wiggles around the corners, so it is a little longer than the segments.
    segments = float(np.sum(np.linalg.norm(np.diff(VERTICES, axis=0), axis=1)))
    assert segments < curve.length < 1.02 * segments
    half = curve.parameter_at(curve.length / 2)
    assert curve.arc_length(half) == pytest.approx(curve.length / 2, rel=1e-9)


def test_closest_point_matches_brute_force(curve, dense):
    rng = np.random.default_rng(3)
    u0 = rng.uniform(curve.start, curve.end, 200)
    positions = curve.points(u0) + rng.normal(scale=3e-4, size=(200, 3))
    for p in positions:
        c = curve.closest(p)
        _, d = brute_force(dense, p)
        # The brute force is on a grid: it can only be a little worse.
        assert d - 1e-9 <= c.distance <= d + 1e-12
        assert c.distance == pytest.approx(np.linalg.norm(p - c.point), abs=1e-15)
        # At the closest point the offset is perpendicular to the tangent (or u is an end).
        if curve.start < c.parameter < curve.end:
            assert abs((p - c.point) @ c.tangent) < 1e-9


def test_vectorised_distances_match_brute_force(curve, dense):
    rng = np.random.default_rng(4)
    positions = curve.points(rng.uniform(curve.start, curve.end, 300))
    positions += rng.normal(scale=5e-4, size=positions.shape)
    expected = np.array([brute_force(dense, p)[1] for p in positions])
    np.testing.assert_allclose(curve.distances(positions), expected, atol=1e-9)
    assert np.all(curve.distances(positions) <= expected + 1e-12)


def test_local_search_follows_and_global_search_catches_a_jump(curve):
    line = CurveLine(curve)
    rng = np.random.default_rng(5)
    u = np.linspace(curve.start, curve.end, 3000)
    positions = curve.points(u) + rng.normal(scale=5e-5, size=(3000, 3))
    for p in positions:
        point, tangent = line.line_at(p)
        assert line.last.distance == pytest.approx(curve.closest(p).distance, abs=1e-12)
        np.testing.assert_allclose(point, line.last.point)
        np.testing.assert_allclose(tangent, line.last.tangent)
    # From the end straight back to the start: beyond the ±2 mm window.
    far = curve.point(curve.start) + [0, 0, 1e-4]
    line.line_at(far)
    assert line.last.parameter == pytest.approx(curve.start, abs=1e-6)
    assert line.last.distance == pytest.approx(1e-4, rel=1e-6)


def test_past_the_end_the_closest_point_is_the_end(curve):
    beyond = curve.point(curve.end) + 0.003 * curve.tangent(curve.end)
    c = curve.closest(beyond)
    assert c.parameter == pytest.approx(curve.end)
    assert c.distance == pytest.approx(0.003, rel=1e-6)


def test_shifted_line_is_the_tips_tangent_line_translated(curve):
    tip = CurveLine(curve)
    offset = np.array([0.0, 0.0, 0.05])
    shaft = ShiftedCurveLine(tip, offset)
    p = curve.point(0.03) + [1e-5, -2e-5, 3e-5]
    L0, d = tip.line_at(p)
    S0, e = shaft.line_at(np.array([9.0, 9.0, 9.0]))  # its own position is not used
    np.testing.assert_allclose(S0, L0 + offset)
    np.testing.assert_allclose(e, d)


def test_bad_inputs_are_explained():
    with pytest.raises(FixtureError, match=r"a degree-5 b-spline needs at least 6 sample"):
        PathCurve(np.eye(3))
    with pytest.raises(FixtureError, match=r"^samples 1 and 2 coincide$"):
        PathCurve([[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0], [5, 0, 0]])
    with pytest.raises(FixtureError, match=r"^vertices 0 and 1 coincide$"):
        polyline_samples([[0, 0], [0, 0], [1, 0]], 0.1)
    with pytest.raises(FixtureError, match=r"sample spacing must be finite and > 0 m; got 0"):
        polyline_samples([[0, 0], [1, 0]], 0)
    with pytest.raises(FixtureError, match=r"the offset of C2 must be 3 finite numbers"):
        ShiftedCurveLine(None, [0, 1])


def test_a_path_too_long_or_cut_too_fine_is_refused_before_it_is_built():
    # 1000 km of vertices (typed in mm, say): its table alone would take hundreds of GB.
    with pytest.raises(FixtureError, match=r"^the path is 1e\+06 m long, more than 10 m"):
        polyline_samples([[0, 0], [1e6, 0]], 0.002)
    with pytest.raises(FixtureError, match=r"^the path is 20 m long, more than 10 m"):
        PathCurve(np.c_[np.linspace(0, 20, 50), np.zeros(50), np.zeros(50)])
    with pytest.raises(FixtureError, match=r"cuts the 0.05 m path into 50000001 samples, more "):
        polyline_samples([[0, 0], [0.05, 0]], 1e-9)
    # A subnormal spacing: the count overflows an int (an OverflowError had come out).
    with pytest.raises(FixtureError, match=r"into infinitely many samples, more than"):
        polyline_samples([[0, 0], [0.05, 0]], 5e-324)


def test_tracked_parameters_stay_on_the_stretch_followed_where_the_path_crosses_itself():
    # A figure 8 (its first and third legs cross at (5, 5) mm): a tip 20 µm beside the first
    # leg is, within 28 µm of the crossing, closer to the third; the globally closest point
    # jumped there, which had read a fifth of the path as four fifths of it.
    samples, _ = polyline_samples([[0, 0], [0.01, 0.01], [0.01, 0], [0, 0.01]], 0.002)
    curve = PathCurve(samples)
    u = np.linspace(0.005, 0.009, 401)  # along the first leg, through the crossing at 7.07 mm
    positions = curve.points(u) + 2e-5 * np.array([1.0, -1.0, 0.0]) / math.sqrt(2.0)
    np.testing.assert_allclose(curve.tracked_parameters(positions), u, atol=1e-6)
    assert curve.closest_parameters(positions).max() > 0.6 * curve.end  # the third leg


def test_tracking_keeps_to_a_hairpins_leg_where_the_legs_are_closer_than_the_table():
    # Near the apex the legs are 18–30 µm apart, under the table's 50 µm spacing: the window's
    # nearest entry could lie on the other leg, and the tracked point had jumped across.
    samples, _ = polyline_samples([[0, 0], [0.01, 0], [0, 0.0003]], 0.002)
    curve = PathCurve(samples)
    u = np.arange(curve.start, curve.end, 2e-5)
    tracked = curve.tracked_parameters(curve.points(u))
    assert np.abs(np.diff(tracked)).max() < 1e-4  # m: no jump between the legs
    np.testing.assert_allclose(tracked, u, atol=1e-6)


def test_departure_from_the_polyline_is_the_corners_overshoot():
    from vf_drake.curves import departure_from_polyline

    vertices = np.c_[VERTICES, np.zeros(len(VERTICES))]
    samples, _ = polyline_samples(VERTICES, 0.002)
    distance, p_W = departure_from_polyline(PathCurve(samples), vertices)
    assert 1e-4 < distance < 3e-4  # m: the default path's corners
    assert np.min(np.linalg.norm(vertices - p_W, axis=1)) < 2e-3  # near a corner
    straight = PathCurve(np.c_[np.linspace(0, 0.01, 8), np.zeros(8), np.zeros(8)])
    assert departure_from_polyline(straight, [[0, 0, 0], [0.01, 0, 0]])[0] < 1e-12


@pytest.mark.parametrize("step", [1e-3, 2.5e-3])
def test_tracking_keeps_to_the_stretch_followed_across_a_long_step(step):
    # The figure 8 again, in steps of up to 2.5 mm (a 150 ms period at 17 mm/s): past the local
    # window the search had taken the globally nearest point, on the third leg.
    samples, _ = polyline_samples([[0, 0], [0.01, 0.01], [0.01, 0], [0, 0.01]], 0.002)
    curve = PathCurve(samples)
    u = np.sort(np.r_[np.arange(0.0, 0.012, step), 0.00707 + 5e-6])  # by the crossing
    positions = curve.points(u) + 2e-5 * np.array([1.0, -1.0, 0.0]) / math.sqrt(2.0)
    np.testing.assert_allclose(curve.tracked_parameters(positions), u, atol=1e-5)


def test_a_reset_line_starts_from_the_curves_start():
    # A closed loop: its end is at its start. A line tracked to the end by a last run, and not
    # reset, would find the tip there at the end: the path done at once. The problem resets
    # its fixtures' lines (the controller does, at initialization).
    from vf_drake import MoveAlongLine, TaskFrame, VirtualFixtureProblem

    from mixed_arm import make_mixed_arm

    samples, _ = polyline_samples([[0, 0], [0.01, 0], [0.01, 0.01], [0, 0.01], [0, 0]], 0.002)
    curve = PathCurve(samples)
    line = CurveLine(curve)
    problem = VirtualFixtureProblem(
        make_mixed_arm(), [MoveAlongLine("on_loop", TaskFrame("tip", "tool"), line)]
    )
    for u in np.linspace(0.0, curve.end, 400):  # a run along the loop to its end
        line.closest(curve.point(u))
    assert line.last.parameter == pytest.approx(curve.end)
    problem.Reset()
    assert line.closest(curve.point(curve.end)).parameter < 1e-6
