"""Application 3, suturing: the bite geometry, the five substeps, the metrics and a full run."""

import math

import numpy as np
import pytest

from vf_drake import FixtureError, FollowInput, ScenarioError, VirtualFixtureProblem
from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.kinematics import FrameKinematics
from vf_drake.logs import TrialLog
from vf_drake.scenario import CheckScenario, LoadScenario
from vf_drake.simulation import RunScenario
from vf_drake.tasks.suturing import BITE, SUBSTEPS, Suturing, plot_suturing
from vf_drake.tasks.suturing_geometry import (
    BiteGeometry,
    rotation_about,
    rotation_taking,
    surface_crossings,
)

from scenario_tasks import build_task

R = 0.030 / (0.75 * math.pi)  # the 3/8-circle 30 mm needle
H = 0.001


def _angle(a, b) -> float:
    return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), a @ b))


def _scenario(name="suturing", **overrides):
    scenario = LoadScenario(DIAGRAMS_DIR / f"{name}.yaml", **overrides)
    scenario.plant.mode = "kinematic"  # fast; the dynamic targets are measured by the CLI
    return scenario


@pytest.fixture(scope="module")
def built():
    return build_task(_scenario())


@pytest.fixture(scope="module")
def task(built):
    return built[0]


# ---------------------------------------------------------------- geometry


@pytest.fixture(scope="module")
def flat():
    """A bite on the horizontal plane z = 0, from (−6.75, 0, 0) mm to (+6.75, 0, 0) mm."""
    return BiteGeometry.Make([-0.00675, 0, 0], [0.00675, 0, 0], [0, 0, 2.0], R)


def test_the_ideal_circle_passes_through_entry_and_exit_with_the_needle_radius(flat):
    g = flat
    h = math.sqrt(R**2 - 0.00675**2)
    np.testing.assert_allclose(g.center_W, [0, 0, h], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(g.entry_W - g.center_W), R)
    np.testing.assert_allclose(np.linalg.norm(g.exit_W - g.center_W), R)
    np.testing.assert_allclose(g.normal_W, [0, 0, 1])
    np.testing.assert_allclose(g.chord_W, [1, 0, 0])
    np.testing.assert_allclose(g.plane_normal_W, [0, -1, 0])  # û × n̂
    assert math.degrees(g.arc_angle) == pytest.approx(64.0303, abs=1e-4)
    assert g.depth == pytest.approx(R - h) and g.depth * 1e3 == pytest.approx(1.9365, abs=1e-4)


def test_the_entry_direction_is_the_tangent_into_the_tissue(flat):
    g = flat
    e = g.entry_direction_W
    assert e @ (g.entry_W - g.center_W) == pytest.approx(0.0, abs=1e-15)
    assert e @ g.normal_W < 0 and e @ g.chord_W > 0  # down into the tissue, toward the exit
    assert _angle(e, -g.normal_W) == pytest.approx(math.degrees(math.acos(0.00675 / R)))
    assert g.exit_direction_W @ g.normal_W > 0  # out of the tissue at b


def test_points_angles_and_distances_on_the_circle(flat):
    g = flat
    np.testing.assert_allclose(g.point_at(0.0), g.entry_W, atol=1e-15)
    np.testing.assert_allclose(g.point_at(g.arc_angle), g.exit_W, atol=1e-15)
    angles = np.linspace(-1.0, 2.0, 7)
    points = g.point_at(angles)
    np.testing.assert_allclose(g.angle_of(points), angles, atol=1e-12)
    np.testing.assert_allclose(g.distance_to_circle(points), 0.0, atol=1e-15)
    # The arc between a and b is under the surface, its midpoint at the greatest depth.
    assert np.all(g.height(g.point_at(np.linspace(0.01, g.arc_angle - 0.01, 9))) < 0)
    assert g.height(g.point_at(0.5 * g.arc_angle)) == pytest.approx(-g.depth)
    # Off the circle: 1 mm out of the plane and 2 mm radially out → √5 mm.
    p = g.center_W + (R + 0.002) * np.array([1.0, 0, 0]) + 0.001 * g.plane_normal_W
    assert g.distance_to_circle(p) == pytest.approx(math.sqrt(5) * 1e-3)
    assert g.distance_to_circle(g.center_W) == pytest.approx(R)


def test_a_tilted_normal_is_made_perpendicular_to_the_chord():
    g = BiteGeometry.Make([0, 0, 0], [0.01, 0, 0], [0.3, 0, 1.0], R)
    np.testing.assert_allclose(g.normal_W, [0, 0, 1], atol=1e-15)


@pytest.mark.parametrize(
    ("entry", "exit_", "normal", "radius", "message"),
    [
        ([0, 0, 0], [0.03, 0, 0], [0, 0, 1], R, "the entry and exit points are 30.00 mm apart; "
         "a needle of radius 12.73 mm reaches at most 25.46 mm"),
        ([0, 0, 0], [0, 0, 0], [0, 0, 1], R, "the entry and exit points coincide"),
        ([0, 0, 0], [0.01, 0, 0], [1, 0, 0], R,
         "the surface normal is parallel to the entry–exit line"),
        ([0, 0, 0], [0.01, 0, 0], [0, 0, 1], -1.0,
         "the needle radius must be finite and > 0 m; got -1.0"),
    ],
)  # fmt: skip
def test_impossible_bites_raise(entry, exit_, normal, radius, message):
    with pytest.raises(FixtureError) as info:
        BiteGeometry.Make(entry, exit_, normal, radius)
    assert str(info.value) == message


def test_rotation_taking_turns_one_vector_onto_another():
    f, t = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    np.testing.assert_allclose(rotation_taking(f, t) @ f, t, atol=1e-15)
    np.testing.assert_allclose(rotation_taking(f, -f) @ f, -f, atol=1e-15)
    np.testing.assert_allclose(rotation_taking(f, f), np.eye(3))
    # About a given axis: the long way round is taken if that is what the axis gives.
    R_about = rotation_taking(f, t, about=[0, 0, -1.0])
    np.testing.assert_allclose(R_about @ f, t, atol=1e-15)
    np.testing.assert_allclose(R_about, rotation_about([0, 0, 1.0], math.pi / 2), atol=1e-15)


def test_crossings_are_interpolated_and_the_last_track_counts():
    # Dip in at x = 1, come out at x = 2 (a false start); then in at x = 5 and out at x = 8.
    x = np.arange(0.0, 10.0, 1.0) + 0.25
    height = np.array([1.0, -1.0, 1.0, 1.0, 1.0, -1.0, -3.0, -1.0, 1.0, 1.0])
    p = np.column_stack((x, np.zeros_like(x), height))
    c = surface_crossings(p, height, t=x)
    np.testing.assert_allclose(c.entry_W, [4.75, 0, 0])
    np.testing.assert_allclose(c.exit_W, [7.75, 0, 0])
    assert (c.entry_index, c.exit_index) == (5, 8)
    assert c.entry_time == pytest.approx(4.75) and c.exit_time == pytest.approx(7.75)


def test_no_crossing_gives_none():
    above = surface_crossings(np.zeros((3, 3)), np.array([1.0, 0.5, 0.2]))
    assert above.entry_W is None and above.exit_W is None
    stays_in = surface_crossings(np.zeros((3, 3)), np.array([1.0, -0.5, -0.2]))
    assert stays_in.entry_W is not None and stays_in.exit_W is None


# --------------------------------------------------------- the scenario's scene


def test_the_scene_is_the_paper_needle_and_tissue_at_an_awkward_angle(task):
    g = task.geometry
    assert task.needle_radius == pytest.approx(R, abs=1e-9)  # measured on the tool model
    assert np.linalg.norm(g.exit_W - g.entry_W) == pytest.approx(0.0135)
    up = np.array([0, 0, 1.0])
    assert _angle(g.normal_W, up) == pytest.approx(60.0, abs=1e-6), "surface 60° from level"
    # For the bite the tool axis (plane normal) lies in the surface along the wound line.
    assert _angle(g.plane_normal_W, -up) == pytest.approx(30.0, abs=1e-6)
    assert g.plane_normal_W @ g.normal_W == pytest.approx(0.0, abs=1e-12)


def test_the_start_is_away_from_the_entry_and_misaligned(task, built):
    g = task.geometry
    model = built[1]
    tip0 = task.context.kinematics(task.tip)
    assert np.linalg.norm(tip0.p_WF - g.entry_W) == pytest.approx(0.015, abs=1e-5)
    assert g.height(tip0.p_WF) > 0.005, "the tip starts above the tissue"
    assert _angle(tip0.axis_W, -g.normal_W) == pytest.approx(40.0, abs=0.01)
    R1 = task.targets[0]
    assert _angle(-R1[:, 1], g.plane_normal_W) == pytest.approx(25.0, abs=0.01)
    lower = model.plant.GetPositionLowerLimits()
    upper = model.plant.GetPositionUpperLimits()
    assert np.all((lower < model.q0) & (model.q0 < upper))


def test_each_substep_target_is_the_paper_pose(task):
    g = task.geometry
    R1, R2, R3, R4 = task.targets
    # Tip frame columns: radial, −plane normal, tangent.
    np.testing.assert_allclose(R1[:, 2], -g.normal_W, atol=1e-12)  # 1: tangent on −n̂
    np.testing.assert_allclose(R1[:, 2] @ task.tangent_axis_W, 0.0, atol=1e-12)
    np.testing.assert_allclose(R2[:, 2], -g.normal_W, atol=1e-12)  # 2: tangent kept,
    np.testing.assert_allclose(-R2[:, 1], g.plane_normal_W, atol=1e-12)  # plane on m̂
    np.testing.assert_allclose(R3, R2)  # 3: penetrate without turning
    np.testing.assert_allclose(R4[:, 2], g.entry_direction_W, atol=1e-12)  # 4: tangent on ê
    np.testing.assert_allclose(-R4[:, 1], g.plane_normal_W, atol=1e-12)
    # From the penetrated tip, the centre at the end of substep 4 is d below the ideal one.
    center = task.depth_point_W - g.radius * R4[:, 0]
    np.testing.assert_allclose(center, g.center_W - 3e-4 * g.normal_W, atol=1e-12)


def test_five_substeps_with_the_paper_fixtures_and_tolerances(task):
    phases = task.phases()
    assert [p.name for p in phases] == list(SUBSTEPS)
    kinds = [[type(f).__name__ for f in p.fixtures] for p in phases]
    # The paper's VF3 + VF4, VF1 + VF2, VF3 (+ VF2 × 2), VF1 + VF2, VF1 + VF2; then the measures.
    assert kinds[0] == ["MoveAlongLine", "RotateAroundLine", "OnlyCloser", "OnlyCloser"]
    assert kinds[1] == ["StayOnPoint", "MaintainDirection", "OnlyCloser"]
    assert kinds[2] == ["MoveAlongLine", "MaintainDirection", "MaintainDirection", "OnlyCloser"]
    assert kinds[3] == ["StayOnPoint", "MaintainDirection", "OnlyCloser"]
    assert kinds[4] == ["StayOnPoint", "MaintainDirection"]
    measured = [[type(g.measure.measure).__name__ for g in p.goals] for p in phases[:4]]
    assert measured == [
        ["StayOnPoint", "MaintainDirection"],
        ["MaintainDirection"],
        ["StayOnPoint"],
        ["MaintainDirection"],
    ]
    assert phases[4].fixtures[0].frame.name == "needle_center"
    np.testing.assert_allclose(phases[4].fixtures[0].point_W, task.geometry.center_W)
    assert not phases[4].goals
    for p in phases[:4]:
        measures = [g.measure for g in p.goals]
        assert measures and all(m in p.fixtures for m in measures)
        for m in measures:  # "only motions that bring the needle closer"
            assert (m.tolerance, m.recovery, m.bounded_nominal) == (0.0, "approach", "follow")
        for f in p.fixtures:
            if f not in measures:
                expected = 5e-4 if f.acts_on == "translation" else math.radians(0.25)
                assert f.tolerance == pytest.approx(expected)
    assert phases[0].fixtures[1].hold_roll, "substep 1 turns about one axis only"


def _step(problem, q, V, phase):
    result = problem.Solve(q, np.asarray(V, dtype=float), H, phase=phase)
    assert result.report.status.moves, result.report.message
    return q + result.report.dq


def test_align_substeps_allow_only_motion_toward_the_target(task, built):
    model = built[1]
    problem = VirtualFixtureProblem(
        model.plant, phases=task.phases(), command_frame=task.command_frame()
    )
    g = task.geometry
    q0 = model.q0

    def tip(q):
        return problem.FrameKinematics(q, "needle_tip")

    toward = g.entry_W - tip(q0).p_WF
    toward /= np.linalg.norm(toward)
    distance0 = np.linalg.norm(tip(q0).p_WF - g.entry_W)
    q_in = _step(problem, q0, np.r_[0, 0, 0, 0.005 * toward], 0)
    q_out = _step(problem, q0, np.r_[0, 0, 0, -0.005 * toward], 0)
    # Toward: 5 mm/s for 1 ms; away: refused (the distance may not grow).
    assert distance0 - np.linalg.norm(tip(q_in).p_WF - g.entry_W) == pytest.approx(5e-6, rel=0.02)
    assert np.linalg.norm(tip(q_out).p_WF - g.entry_W) - distance0 < 1e-9
    # Turning the tangent toward −n̂ about k̂ passes; turning it back is refused.
    k = task.tangent_axis_W
    angle0 = _angle(tip(q0).axis_W, -g.normal_W)
    q_turn = _step(problem, q0, np.r_[0.5 * k, 0, 0, 0], 0)
    q_back = _step(problem, q0, np.r_[-0.5 * k, 0, 0, 0], 0)
    turned = angle0 - _angle(tip(q_turn).axis_W, -g.normal_W)
    assert turned == pytest.approx(math.degrees(5e-4), rel=0.02)
    assert _angle(tip(q_back).axis_W, -g.normal_W) - angle0 < 1e-7


def test_manual_mode_has_the_same_substeps_and_goals_but_no_bounds():
    scenario = _scenario("suturing_manual")
    assert scenario.task.manual
    manual, _ = build_task(scenario)
    phases = manual.phases()
    assert [p.name for p in phases] == list(SUBSTEPS)
    for p in phases:
        assert len(p.fixtures) == 1 and isinstance(p.fixtures[0], FollowInput)
    assert [len(p.goals) for p in phases] == [2, 1, 1, 1, 0]
    reference = _scenario()
    assert scenario.surgeon == reference.surgeon, "the same simulated surgeon"
    assert scenario.robot.initial_positions == reference.robot.initial_positions


def test_the_surgeon_aims_at_each_substep_target(task, built):
    g = task.geometry
    kin = {f.name: task.context.kinematics(f) for f in task.intent_frames()}
    intent = task.intent(0.0, kin, 0)
    toward = g.entry_W - kin["needle_tip"].p_WF
    assert _angle(intent[3:], toward) == pytest.approx(0.0, abs=1e-6)
    assert np.linalg.norm(intent[3:]) == pytest.approx(task.context.surgeon.speed)
    assert _angle(intent[:3], task.tangent_axis_W) == pytest.approx(0.0, abs=1e-6)
    # The bite: a roll about the needle centre (the centre does not move) ...
    bite = task.intent(0.0, kin, BITE)
    center = kin["needle_center"]
    v_center = bite[3:] + np.cross(bite[:3], center.p_WF - kin["needle_tip"].p_WF)
    np.testing.assert_allclose(v_center, 0.0, atol=1e-15)
    np.testing.assert_allclose(bite[:3], task.context.surgeon.angular_speed * center.axis_W)
    # ... until the tip is past the exit.
    past = dict(kin)
    past["needle_tip"] = _fake_kinematics(g.point_at(g.arc_angle + math.radians(16)), g)
    np.testing.assert_allclose(task.intent(0.0, past, BITE), 0.0)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("goal_tolerance", 5e-4, "must be < penetration_depth (0.0003 m), or substep 3 would "
         "end before the tip goes in; got 0.0005"),
        ("representation", "round", "must be 'exact' or 'polyhedral'; got 'round'"),
        ("tip_frame", "tip", "no task frame 'tip'; valid choices: 'needle_center' or "
         "'needle_tip'"),
        ("exit_frame", "", "needs the name of a frame of the scene"),
    ],
)  # fmt: skip
def test_bad_settings_name_the_field(field, value, message):
    scenario = _scenario()
    setattr(scenario.task, field, value)
    with pytest.raises(ScenarioError) as info:
        CheckScenario(scenario, origin="s.yaml")
    assert str(info.value) == f"s.yaml: field 'task.{field}': {message}"


def test_an_unknown_entry_frame_names_the_field():
    scenario = _scenario()
    scenario.task.entry_frame = "nowhere"
    with pytest.raises(ScenarioError) as info:
        build_task(scenario)
    assert str(info.value).startswith("field 'task.entry_frame': no body or frame named 'nowhere'")


# ---------------------------------------------------------------- metrics


def _fake_kinematics(p_W, g, axis_W=None):
    axis = g.plane_normal_W if axis_W is None else axis_W
    return FrameKinematics(np.asarray(p_W, float), np.eye(3), np.asarray(axis, float), None)


def _synthetic_log(task, offset, plane_tilt_deg):
    """A trial whose 'q' is [tip position, needle-plane normal]: substeps 1–3 above the
    tissue, then the ideal circle shifted ``offset`` (m) along the plane normal m̂."""
    g = task.geometry
    above = np.tile(g.entry_W + 0.005 * g.normal_W, (30, 1))
    angles = np.linspace(-0.2, g.arc_angle + 0.3, 400)
    circle = g.point_at(angles) + offset * g.plane_normal_W
    tip = np.vstack((above, circle))
    phase = np.r_[np.repeat([0, 1, 2], 10), np.where(angles < 0.05, 3, BITE)]
    axis = rotation_about(g.chord_W, math.radians(plane_tilt_deg)) @ g.plane_normal_W
    q = np.column_stack((tip, np.tile(axis, (len(tip), 1))))
    k = len(q)
    zeros = np.zeros((k, 6))
    return TrialLog(
        t=np.arange(k) * H, q=q, v=np.zeros_like(q), q_cmd=q, status=np.zeros((k, 4)),
        fixture_errors=np.zeros((k, 0)), goal_errors=np.zeros((k, 2)), user_input=zeros,
        input_valid=np.ones(k), phase=phase.astype(float), twist=zeros, intent=zeros,
        tremor=zeros, meta={"scenario": "synthetic", "seed": 0},
    )  # fmt: skip


def _fake_encoder(task):
    def kinematics(frame, q):
        return _fake_kinematics(q[:3], task.geometry, q[3:6])

    return kinematics


def test_metrics_measure_where_the_tip_crosses_the_surface(task):
    offset = 2e-4
    log = _synthetic_log(task, offset, plane_tilt_deg=1.0)
    m = task.metrics(log, _fake_encoder(task))
    assert m["entry_error"].values[0] == pytest.approx(0.2, rel=1e-5)
    assert m["exit_error"].values[0] == pytest.approx(0.2, rel=1e-5)
    assert (m["entry_error"].unit, m["entry_error"].per_tick) == ("mm", False)
    path = m["needle_path_error"]
    assert path.unit == "mm" and path.per_tick
    np.testing.assert_allclose(path.values, 0.2, rtol=1e-9)
    # Only the bite up to the exit is scored: the bite's samples with angle ≤ the arc.
    g = task.geometry
    angles = np.linspace(-0.2, g.arc_angle + 0.3, 400)
    in_bite = (angles >= 0.05) & (angles <= g.arc_angle + 1e-9)
    assert len(path.values) == pytest.approx(np.count_nonzero(in_bite), abs=1)
    np.testing.assert_allclose(m["bite_plane_error"].values, 1.0)
    assert m["bite_depth"].values[0] == pytest.approx(g.depth * 1e3, rel=1e-3)
    assert m["substeps_reached"].values[0] == 5.0


def test_substep_durations_run_from_switch_to_switch_and_the_bite_to_the_exit(task):
    log = _synthetic_log(task, 0.0, 0.0)
    m = task.metrics(log, _fake_encoder(task))
    durations = m["substep_durations"]
    assert (durations.unit, durations.group, durations.per_tick) == ("s", "values", False)
    assert len(durations.values) == 5
    np.testing.assert_allclose(durations.values[:3], 10 * H)
    bite_start = log.t[np.flatnonzero(log.phase == BITE)[0]]
    align_entry_start = log.t[np.flatnonzero(log.phase == 3)[0]]
    assert durations.values[3] == pytest.approx(bite_start - align_entry_start)
    crossing = surface_crossings(log.q[:, :3], task.geometry.height(log.q[:, :3]), log.t)
    assert durations.values[4] == pytest.approx(crossing.exit_time - bite_start)
    assert m["substep_duration.5_bite"].values[0] == durations.values[4]


def test_a_tip_that_never_enters_scores_nan_and_missing_substeps(task):
    log = _synthetic_log(task, 0.0, 0.0).truncated(25)  # substeps 1–3 only, above the tissue
    m = task.metrics(log, _fake_encoder(task))
    assert math.isnan(m["entry_error"].values[0]) and math.isnan(m["exit_error"].values[0])
    assert m["substeps_reached"].values[0] == 3.0
    assert np.isnan(m["substep_durations"].values[3:]).all()


def test_path_error_is_against_each_substep_ideal_path(task):
    g = task.geometry
    side = np.cross(task.approach_line.direction_W, g.normal_W)
    side /= np.linalg.norm(side)
    points = np.array(
        [
            g.entry_W + 0.010 * task.approach_line.direction_W * -1 + 0.001 * side,
            g.entry_W + 0.0003 * g.chord_W,
            g.entry_W - 0.002 * g.normal_W + 0.0004 * g.chord_W,
            task.depth_point_W + 0.0005 * g.normal_W,
            g.point_at(0.4) + 0.0006 * g.plane_normal_W,
        ]
    )
    np.testing.assert_allclose(
        task.path_error(points, np.arange(5)), [1e-3, 3e-4, 4e-4, 5e-4, 6e-4], rtol=1e-9
    )


def test_the_plot_is_written(task, tmp_path):
    path = tmp_path / "suturing.png"
    logs = [_synthetic_log(task, 1e-4, 0.5), _synthetic_log(task, -1e-4, 0.0)]
    plot_suturing(task, logs, _fake_encoder(task), path)
    assert path.stat().st_size > 20_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------- runs


def _tip_off_line(task, result):
    from vf_drake.simulation import Kinematics

    sim = result.simulations[0]
    kinematics = Kinematics(sim.model.plant)
    log = result.logs[0]
    trace = task.trace(log, kinematics)
    return task.path_error(trace.p_tip_W, trace.phase)


def test_without_fixtures_the_same_surgeon_strays_from_the_line():
    fixtures = RunScenario(_scenario(duration=1.0), progress=False)
    manual = RunScenario(_scenario("suturing_manual", duration=1.0), progress=False)
    guided = _tip_off_line(fixtures.simulations[0].task, fixtures)
    free = _tip_off_line(manual.simulations[0].task, manual)
    assert np.all(fixtures.logs[0].phase == 0) and np.all(manual.logs[0].phase == 0)
    assert np.max(guided) < 0.03e-3, "VF3 holds the tip on the line to the entry"
    assert np.max(free) > 0.1e-3, "tremor, drift and wobble move a free hand off it"
    np.testing.assert_array_equal(fixtures.logs[0].twist[0], manual.logs[0].twist[0])


def test_a_full_run_reaches_every_substep_and_hits_entry_and_exit():
    result = RunScenario(_scenario(duration=9.6), progress=False)  # the tip exits at 9.1 s
    log = result.logs[0]
    assert np.all(log.status[:, 0] == 0), "no tick held"
    assert np.all(np.diff(log.phase) >= 0) and set(np.unique(log.phase)) == {0, 1, 2, 3, 4}
    m = result.metrics
    errors, values = m["errors"], m["values"]
    assert values["substeps_reached"]["mean"] == 5.0
    for name in ("entry_error", "exit_error"):
        assert errors[name]["unit"] == "mm"
        assert errors[name]["mean"] < 0.01, name  # the target is 0.1 mm
    assert errors["needle_path_error"]["mean"] < 0.01
    assert errors["needle_path_error"]["max"] < 0.3  # the 0.3 mm penetration, corrected
    durations = values["substep_durations"]
    assert durations["unit"] == "s" and durations["max"] > 0
    for i, name in enumerate(SUBSTEPS):
        assert values[f"substep_duration.{i + 1}_{name}"]["mean"] > 0
    assert isinstance(result.simulations[0].task, Suturing)
