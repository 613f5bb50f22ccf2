"""Tests of KeepClear: rows from SceneGraph's geometry, the bound after a step, the closed loop."""

import numpy as np
import pytest
from pydrake.math import RigidTransform

from vf_drake import FixtureError, FollowInput, KeepClear, Status, TaskFrame, VirtualFixtureProblem

from clearance_scene import WALL, Box, MakeClearanceScene, SetQ

TIP = TaskFrame("tool_tip", "tool_tip")
H = 1e-3  # control period (s)


@pytest.fixture(scope="module")
def wall_scene():
    return MakeClearanceScene()


@pytest.fixture(scope="module")
def sinus_scene():
    return MakeClearanceScene((), sinus=True)


def pair_distance(fixture, tick, q, pair) -> float:
    """The exact φ (m) of the same geometry pair's same feature at q. A pair is reported once
    per witness: two edges at their common vertex, or two neighbouring pieces at their shared
    edge, give it under either name — then the one whose witness is nearest is the same
    distance function."""
    SetQ(tick, q)
    pairs = fixture.ClosestPairs(tick.plant_context, 1.0)
    key = (pair.robot_geometry, pair.forbidden_geometry, pair.feature)
    for p in pairs:
        if (p.robot_geometry, p.forbidden_geometry, p.feature) == key:
            return p.distance
    same = [p for p in pairs if p.robot_geometry == pair.robot_geometry]
    return min(same, key=lambda p: np.linalg.norm(p.p_WR - pair.p_WR)).distance


def check_rows_against_finite_differences(fixture, tick, q, step=1e-6, atol=2e-6):
    """Each row n̂ᵀJ_v equals ∂φ/∂q by central differences, and the margin is φ − d_min."""
    SetQ(tick, q)
    fixture.Prepare(tick)
    C, margin, _ = fixture._rows
    pairs = fixture.last_pairs
    assert pairs, "no pair within the influence distance"
    for k, pair in enumerate(pairs):
        assert margin[k] == pytest.approx(pair.distance - fixture.min_distance, abs=1e-15)
        gradient = np.zeros(len(q))
        for j in range(len(q)):
            e = np.zeros(len(q))
            e[j] = step
            up = pair_distance(fixture, tick, q + e, pair)
            down = pair_distance(fixture, tick, q - e, pair)
            gradient[j] = (up - down) / (2 * step)
        np.testing.assert_allclose(C[k], gradient, atol=atol, err_msg=f"row {k}")
    return len(pairs)


def test_rows_match_finite_differences_against_a_box(wall_scene):
    _, plant, tick = wall_scene
    walls = KeepClear(
        "walls", plant, ["tool"], ["wall"], min_distance=5e-4, influence_distance=3e-3
    )
    rng = np.random.default_rng(0)
    for _ in range(4):
        q = rng.normal(size=7) * [3e-4, 3e-4, 3e-4, 0.005, 0.005, 0.3, 0.001]
        check_rows_against_finite_differences(walls, tick, q)


def test_the_capture_interval_is_the_clearances_within_the_capture(wall_scene):
    """A clearance's error is one-sided (≤ 0 inside d_min): capture_interval() agrees with
    violation() — the controller's FIXTURE_LOST test is one comparison a tick."""
    _, plant, _ = wall_scene
    walls = KeepClear("walls", plant, ["tool"], ["wall"], min_distance=5e-4)
    lo, hi = walls.capture_interval()
    for error in np.linspace(-5e-3, 5e-3, 60):
        assert (lo <= error <= hi) == (walls.violation(error) <= walls.capture_distance)


def test_rows_match_finite_differences_against_the_sinus_walls(sinus_scene):
    """The shaft deep in the passage, near its convex wall pieces (several rows at once)."""
    _, plant, tick = sinus_scene
    walls = KeepClear(
        "walls", plant, ["tool"], ["sinus_passage"], min_distance=5e-4, influence_distance=3e-3
    )
    # Tip 60 mm down the passage, the shaft leaning on the walls (from a sinus_path run).
    q = np.array([0.004, 0.0, -0.029, 0.065, -0.146, 0.0, 0.029])
    assert check_rows_against_finite_differences(walls, tick, q) >= 3


def test_rows_subtract_a_moving_forbidden_body(wall_scene):
    """Against a body that moves with the stage, moving the stage changes nothing: the stage's
    columns of the rows are 0; the others match finite differences to SceneGraph's (FCL's)
    accuracy, which measures moving forbidden geometry."""
    _, plant, tick = wall_scene
    column = KeepClear(
        "column", plant, ["tool"], ["stage_z_link"], min_distance=0.0, influence_distance=1.0
    )
    q = np.array([0.01, -0.005, 0.0, 0.1, -0.2, 0.3, 0.02])
    check_rows_against_finite_differences(column, tick, q, step=1e-5, atol=2e-4)
    C = column._rows[0]
    np.testing.assert_allclose(C[: len(column.last_pairs), :3], 0.0, atol=1e-12)
    assert all(p.p_BF is not None for p in column.last_pairs)


def push_into_wall(plant, diagram, fixtures, V, ticks, q0=None):
    """Closes the loop q ← q + Δq with the user pushing V; returns (q per tick, statuses)."""
    problem = VirtualFixtureProblem(
        plant, [FollowInput("push", TIP, components="translation"), *fixtures], diagram=diagram
    )
    q = np.zeros(7) if q0 is None else q0.copy()
    qs, statuses = [], []
    for _ in range(ticks):
        result = problem.Solve(q, V, H)
        statuses.append(result.report.status)
        q = q + result.report.dq
        qs.append(q.copy())
    return np.array(qs), statuses


def smallest_distance(fixture, tick, q) -> float:
    SetQ(tick, q)
    pairs = fixture.ClosestPairs(tick.plant_context, 0.05, limit=1)
    return pairs[0].distance


def test_bound_holds_after_every_step_and_the_tool_stops_at_d_min(wall_scene):
    """Pushed into the wall at 20 mm/s from 0.19 mm away, the shaft slides to d_min = 0.1 mm
    and no closer (the witness switches between the box's edges and the shaft's ends)."""
    diagram, plant, tick = wall_scene
    walls = KeepClear("walls", plant, ["tool"], ["wall"], min_distance=1e-4)
    assert smallest_distance(walls, tick, np.zeros(7)) == pytest.approx(1.929e-4, abs=1e-6)
    V = np.r_[0.0, 0.0, 0.0, 0.02, 0.003, 0.004]
    qs, statuses = push_into_wall(plant, diagram, [walls], V, 400)
    assert set(statuses) == {Status.OK}
    distances = np.array([smallest_distance(walls, tick, q) for q in qs])
    # The rows are first order: a step of ~20 µm that also turns the shaft may end a few
    # nanometres inside d_min (measured: 13 nm); never more than 0.1 µm.
    assert distances.min() >= 1e-4 - 1e-7
    assert distances[-1] == pytest.approx(1e-4, abs=1e-7)  # it did push against the wall
    # Without the fixture the same push goes through the wall: the test above can fail.
    free, _ = push_into_wall(plant, diagram, [], V, 400)
    assert smallest_distance(walls, tick, free[-1]) < -1e-3


def test_with_an_approach_time_each_step_closes_at_most_h_over_tau_of_the_gap(wall_scene):
    """The same push with τ = 5 ms: the gap to d_min shrinks by at most h/τ = 20 % a tick
    (rows to first order, as above), so the shaft slows down and still ends at d_min."""
    diagram, plant, tick = wall_scene
    walls = KeepClear("walls", plant, ["tool"], ["wall"], min_distance=1e-4, approach_time=5e-3)
    V = np.r_[0.0, 0.0, 0.0, 0.02, 0.003, 0.004]
    qs, statuses = push_into_wall(plant, diagram, [walls], V, 400)
    assert set(statuses) == {Status.OK}
    gaps = np.array([smallest_distance(walls, tick, q) for q in [np.zeros(7), *qs]]) - 1e-4
    assert np.all(gaps[1:] >= 0.8 * gaps[:-1] - 1e-8)
    assert np.any(gaps[1:] <= 0.8 * gaps[:-1] + 1e-8)  # the damper is what stops the push
    assert gaps.min() >= -1e-7 and gaps[-1] == pytest.approx(0.0, abs=1e-7)
    # Without it the first ticks close the whole gap at the user's speed (20 µm a tick).
    hard = KeepClear("walls", plant, ["tool"], ["wall"], min_distance=1e-4)
    hard_qs, _ = push_into_wall(plant, diagram, [hard], V, 5)
    hard_gaps = [smallest_distance(hard, tick, q) - 1e-4 for q in hard_qs]
    assert hard_gaps[3] < 0.8**4 * gaps[0] - 1e-6


def test_a_pair_inside_d_min_is_pushed_out_and_never_gets_closer(wall_scene):
    """Starting 0.31 mm inside the margin (approach recovery): φ never decreases and reaches
    d_min at correction_speed (10 µm a tick here), although the user keeps pushing in."""
    diagram, plant, tick = wall_scene
    walls = KeepClear("walls", plant, ["tool"], ["wall"], min_distance=5e-4, correction_speed=0.01)
    V = np.r_[0.0, 0.0, 0.0, 0.02, 0.0, 0.0]
    qs, statuses = push_into_wall(plant, diagram, [walls], V, 100)
    assert set(statuses) == {Status.OK}
    start = smallest_distance(walls, tick, np.zeros(7))
    distances = np.array([start] + [smallest_distance(walls, tick, q) for q in qs])
    assert start == pytest.approx(1.929e-4, abs=1e-6)
    outside = int(np.argmax(distances >= 5e-4 - 1e-7))
    assert 28 <= outside <= 40  # 0.31 mm at ≤ 10 µm a tick
    # While inside the margin, never closer (to first order, as above); then never inside.
    assert np.all(np.diff(distances[: outside + 1]) >= -1e-7)
    assert distances[outside:].min() >= 5e-4 - 1e-7


def test_far_from_everything_the_rows_are_inert(wall_scene):
    """No pair within the influence distance: zero rows, the margin, no hold (no rank check)."""
    diagram, plant, tick = wall_scene
    walls = KeepClear("walls", plant, ["tool"], ["wall"], min_distance=5e-4, max_pairs=4)
    q = np.array([-0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    SetQ(tick, q)
    walls.Prepare(tick)
    kinematics = VirtualFixtureProblem(plant, [FollowInput("f", TIP)]).FrameKinematics(
        q, "tool_tip"
    )
    rows = walls.compute_rows(kinematics, np.zeros(6), H)
    np.testing.assert_array_equal(rows.bound_matrix, np.zeros((4, 7)))
    np.testing.assert_allclose(rows.bound_offset, 1e-3)
    assert rows.error == 0.0
    problem = VirtualFixtureProblem(plant, [FollowInput("f", TIP), walls], diagram=diagram)
    assert problem.Solve(q, np.r_[0, 0, 0, 0.001, 0, 0], H).report.status == Status.OK


def test_default_forbidden_set_is_the_environment(wall_scene):
    _, plant, _ = wall_scene
    env = KeepClear("env", plant, ["tool"], min_distance=1e-3)
    assert set(env.forbidden_bodies) == {"base", "wall"}
    assert env.robot_bodies == ["tool"]


def test_bodies_may_be_given_as_the_plants_body_objects(wall_scene):
    _, plant, _ = wall_scene
    walls = KeepClear(
        "walls",
        plant,
        [plant.GetBodyByName("tool")],
        [plant.GetBodyByName("wall")],
        min_distance=1e-3,
    )
    assert walls.robot_bodies == ["tool"]
    assert walls.forbidden_bodies == ["wall"]


def test_errors_name_the_problem(wall_scene):
    _, plant, _ = wall_scene
    with pytest.raises(
        FixtureError, match=r"fixture 'w': robot_bodies: no body 'tol'; valid choices: .*'tool'"
    ):
        KeepClear("w", plant, ["tol"], ["wall"], min_distance=1e-3)
    with pytest.raises(FixtureError, match=r"fixture 'w': robot body 'world' has no collision"):
        KeepClear("w", plant, ["world"], ["wall"], min_distance=1e-3)
    with pytest.raises(
        FixtureError, match=r"fixture 'w': forbidden body 'world' has no collision"
    ):
        KeepClear("w", plant, ["tool"], ["world"], min_distance=1e-3)
    with pytest.raises(
        FixtureError, match=r"bodies \['tool'\] are both robot and forbidden bodies"
    ):
        KeepClear("w", plant, ["tool"], ["tool", "wall"], min_distance=1e-3)
    with pytest.raises(
        FixtureError, match=r"influence_distance \(0.001 m\) must exceed min_distance \(0.002 m\)"
    ):
        KeepClear("w", plant, ["tool"], ["wall"], min_distance=2e-3, influence_distance=1e-3)
    with pytest.raises(FixtureError, match=r"max_pairs must be an integer ≥ 1; got 0"):
        KeepClear("w", plant, ["tool"], ["wall"], min_distance=1e-3, max_pairs=0)
    with pytest.raises(FixtureError, match=r"min_distance must be ≥ 0; got -0.001"):
        KeepClear("w", plant, ["tool"], ["wall"], min_distance=-1e-3)
    with pytest.raises(FixtureError, match=r"no body 'nowhere::tool'"):
        KeepClear("w", plant, ["nowhere::tool"], ["wall"], min_distance=1e-3)
    walls = KeepClear("walls", plant, ["tool"], ["wall"], min_distance=1e-3)
    with pytest.raises(
        FixtureError, match=r"fixtures \['walls'\] query geometry: give the problem the Diagram"
    ):
        VirtualFixtureProblem(plant, [FollowInput("f", TIP), walls])
    fresh = KeepClear("fresh", plant, ["tool"], ["wall"], min_distance=1e-3)
    with pytest.raises(
        FixtureError, match=r"fixture 'fresh' queries geometry: Prepare\(tick\) must run"
    ):
        fresh.compute_rows(None, np.zeros(6), H)


def test_ambiguous_body_names_ask_for_the_model():
    _, plant, _ = MakeClearanceScene(
        (WALL, ("base", Box(0.01, 0.01, 0.01), RigidTransform([0.3, 0, 0])))
    )
    with pytest.raises(
        FixtureError,
        match=r"'base' names 2 bodies; use one of \['steady_hand::base', 'obstacles::base'\]",
    ):
        KeepClear("w", plant, ["tool"], ["base"], min_distance=1e-3)
    fixture = KeepClear("w", plant, ["tool"], ["obstacles::base"], min_distance=1e-3)
    assert fixture.forbidden_bodies == ["base"]


def test_reused_broadphase_finds_what_a_fresh_one_finds(sinus_scene, monkeypatch):
    """The broadphase's candidates serve later queries while the shaft moves less than the
    skin: along a walk of small and large steps the pairs are those of a broadphase run anew
    at every query, and it ran anew only after the large steps."""
    _, plant, tick = sinus_scene
    walls = KeepClear(
        "walls", plant, ["tool"], ["sinus_passage"], min_distance=5e-4, influence_distance=3e-3
    )
    query = walls.query
    runs = []
    near = type(query)._Near
    monkeypatch.setattr(type(query), "_Near", lambda self, *a: runs.append(1) or near(self, *a))
    rng = np.random.default_rng(7)
    q = np.array([0.004, 0.0, -0.029, 0.065, -0.146, 0.0, 0.029])
    scale = np.array([1e-4, 1e-4, 1e-4, 2e-3, 2e-3, 1e-2, 1e-4])  # ~0.1 mm of shaft a step
    found = 0
    for k in range(150):
        q = q + rng.normal(size=7) * scale * (20.0 if k % 25 == 24 else 1.0)
        SetQ(tick, q)
        reused = query.Pairs(tick.plant_context, 3e-3)
        query._near = None  # forget the candidates: a fresh broadphase
        fresh = query.Pairs(tick.plant_context, 3e-3)
        key = lambda p: (p.robot_geometry, p.forbidden_geometry, p.feature, p.distance)  # noqa: E731
        assert [key(p) for p in reused] == [key(p) for p in fresh]
        found += len(fresh)
    assert found > 150  # the walk stays among the walls
    fresh_runs = 150
    assert fresh_runs + 6 <= len(runs) < 2 * fresh_runs  # anew after each large step, not each
