"""The path-following task (§22.4.1): build, fixtures, intent, metrics, short runs, figures."""

import logging
import math

import numpy as np
import pytest

from vf_drake import ScenarioError
from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.kinematics import TaskFrameEvaluator
from vf_drake.logs import TrialLog
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import Kinematics, RunScenario
from vf_drake.tasks.path_following import plot_loop_period_study

from scenario_tasks import build_task

EPS3 = 1e-4
#: Long enough to take the first turn (16 mm along the path at 5 mm/s).
THROUGH_FIRST_TURN = 4.0


def _scenario(name="path_following", **overrides):
    scenario = LoadScenario(DIAGRAMS_DIR / f"{name}.yaml", **overrides)
    return scenario


@pytest.fixture(scope="module")
def steady_hand():
    return build_task(_scenario())


@pytest.fixture(scope="module")
def runs():
    """Kinematic runs through the first turn at 1, 40 and 150 ms: period (s) → RunResult."""
    results = {}
    for h in (1e-3, 0.04, 0.15):
        scenario = _scenario(duration=THROUGH_FIRST_TURN, control_period=h)
        scenario.plant.mode = "kinematic"
        results[h] = RunScenario(scenario, progress=False)
    return results


def test_task_builds_two_vf3_a_vf2_upright_and_a_speed_cap_then_a_hold(steady_hand):
    task, _ = steady_hand
    follow, hold = task.phases()
    names = [f.name for f in follow.fixtures]
    assert names == ["tip_on_c1", "shaft_on_c2", "tool_upright", "slow_at_turns"]
    kinds = [type(f).__name__ for f in follow.fixtures]
    assert kinds == ["MoveAlongLine", "MoveAlongLine", "MaintainDirection", "SlowAtTurns"]
    frames = [f.frame.name for f in follow.fixtures]
    assert frames == ["tool_tip", "tool_shaft", "tool_tip", "tool_tip"]
    assert all(f.tolerance == EPS3 for f in follow.fixtures[:2])
    # Upright within the tilt the two VF3 allow across the path: each frame ε₃ off its line.
    upright, slow = follow.fixtures[2:]
    assert upright.tolerance == pytest.approx(math.atan(2 * EPS3 / 0.05))
    np.testing.assert_allclose(upright.direction_W, -task.normal_W)
    # The speed cap reads the tip's closest point on C₁, found by tip_on_c1 first in the tick.
    assert slow.line is task.tip_line and slow.acceleration == 1.0
    # Done once the tip has come along C₁ to within end_threshold of its end.
    assert [g.measure.name for g in follow.goals] == ["tip_to_end"]
    assert follow.goals[0].measure.line is task.tip_line
    assert [f.name for f in hold.fixtures] == ["tip_at_end", "shaft_at_end"]
    # Π is the plate's surface at z = 0.29 m; C₁ interpolates the vertices there.
    np.testing.assert_allclose(task.normal_W, [0, 0, 1])
    np.testing.assert_allclose(task.vertices_W[:, 2], 0.29)
    np.testing.assert_allclose(task.vertices_W[:, :2], task.config.vertices, atol=1e-12)
    np.testing.assert_allclose(task.curve.points(task.curve.sample_parameters)[:, 2], 0.29)
    assert task.curve.degree == 5
    np.testing.assert_allclose(np.degrees(task.turn_angles), [90, 90, 135, 135])
    assert 0.066 < task.curve.length < 0.068


def test_c2_is_c1_raised_by_the_shaft_offset_at_the_tips_closest_point(steady_hand):
    task, _ = steady_hand
    p = task.curve.point(0.02) + [3e-5, -4e-5, 2e-5]
    L0, d = task.tip_line.line_at(p)
    S0, e = task.shaft_line.line_at(p + [0, 0, 0.05])
    np.testing.assert_allclose(S0, L0 + [0, 0, 0.05])
    np.testing.assert_allclose(e, d)
    assert abs(d @ task.normal_W) < 1e-12  # the tangent lies in Π


def test_the_tip_starts_on_the_path_with_the_tool_perpendicular(steady_hand):
    task, model = steady_hand
    context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(context, model.q0)
    tip = TaskFrameEvaluator(model.plant, task.tip).Calc(context)
    np.testing.assert_allclose(tip.p_WF, task.curve.point(0.0), atol=1e-9)
    np.testing.assert_allclose(tip.axis_W, -task.normal_W, atol=1e-9)


def test_intent_pushes_along_the_tangent_and_eases_off_at_the_end(steady_hand):
    task, _ = steady_hand
    speed = task.config.push_speed

    def intent_at(u, phase=0):
        k = type("K", (), {"p_WF": task.curve.point(u)})()
        return task.intent(0.0, {"tool_tip": k}, phase)

    for u in (0.004, 0.02, 0.035, 0.05):
        V = intent_at(u)
        np.testing.assert_allclose(V[:3], 0)
        np.testing.assert_allclose(V[3:], speed * task.curve.tangent(u), atol=1e-12)
    end = task.curve.end
    one_mm_before = task.curve.parameter_at(task.curve.length - 1e-3)
    assert np.linalg.norm(intent_at(one_mm_before)) == pytest.approx(speed / 2, rel=1e-3)
    assert np.linalg.norm(intent_at(end)) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(intent_at(0.02, phase=1), 0)  # held at the end


def test_serial_arm_starts_on_the_path_away_from_singularities():
    task, model = build_task(_scenario("path_following_serial_arm"))
    context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(context, model.q0)
    tip = TaskFrameEvaluator(model.plant, task.tip).Calc(context)
    assert task.curve.distances(tip.p_WF)[0] < 1e-6
    assert math.degrees(math.acos(-tip.axis_W @ task.normal_W)) < 0.01
    assert np.linalg.svd(tip.J_WF, compute_uv=False)[-1] > 0.1


def _body(name):
    """The scenario file below its header comment, without its description and period."""
    text = (DIAGRAMS_DIR / f"{name}.yaml").read_text()
    lines = text[text.index("description:") :].splitlines()
    return [x for x in lines if not x.startswith(("description:", "control_period:"))]


def test_period_scenarios_differ_from_the_main_one_only_in_the_period():
    for name, h in (("path_following_40ms", 0.04), ("path_following_150ms", 0.15)):
        assert _body(name) == _body("path_following")
        assert _scenario(name).control_period == h
    assert _scenario().control_period == 1e-3
    assert _scenario().plant.mode == "dynamic"


def test_short_kinematic_run_stays_within_eps3_and_reports_the_metrics(runs):
    result = runs[1e-3]
    log = result.logs[0]
    assert np.all(log.status[:, 0] == 0), "every tick moved"
    errors, values = result.metrics["errors"], result.metrics["values"]
    for name, unit in (
        ("tip_path_error", "mm"),
        ("turn_path_error", "mm"),
        ("tool_perpendicular_error", "deg"),
        ("tracking_lag", "mm"),
        ("fixture.tip_on_c1", "mm"),
        ("fixture.shaft_on_c2", "mm"),
    ):
        assert errors[name]["unit"] == unit, name
    assert errors["tip_path_error"]["max"] <= EPS3 * 1e3
    assert errors["fixture.shaft_on_c2"]["max"] <= EPS3 * 1e3
    assert errors["tool_perpendicular_error"]["max"] < 0.5
    assert errors["tracking_lag"]["max"] == 0.0  # a kinematic robot is its command
    assert "fixture.slow_at_turns" not in errors  # a speed cap: no error of its own
    # 4 s at 5 mm/s along a 67 mm path, less the aim error and the drift.
    assert values["path_progress"]["unit"] == "fraction"
    assert 0.25 < values["path_progress"]["mean"] < 0.35


def test_turn_errors_grow_with_the_control_period(runs):
    turn = {h: r.metrics["errors"]["turn_path_error"] for h, r in runs.items()}
    assert turn[0.15]["max"] > turn[0.04]["max"] > turn[1e-3]["max"]
    assert turn[0.15]["mean"] > turn[0.04]["mean"] > turn[1e-3]["mean"]
    assert turn[0.15]["max"] > 0.3  # mm: the tip overshoots the 90° turn by a long step
    assert turn[1e-3]["max"] < 0.01


def test_metrics_measure_the_logged_configurations(steady_hand):
    task, model = steady_hand
    kinematics = Kinematics(model.plant)
    names = [model.plant.get_joint(j).name() for j in model.plant.GetJointIndices()]
    q = np.tile(model.q0, (3, 1))
    q[1, names.index("stage_y")] += 5e-5  # 0.05 mm across the first segment
    q[2, names.index("stage_x")] += 0.008  # halfway along it
    q[2, names.index("rcm_a")] += math.radians(0.3)  # tilt the tool 0.3° about the RCM
    q_cmd = q.copy()
    q_cmd[:, names.index("stage_z")] += 2e-5
    zeros6 = np.zeros((3, 6))
    log = TrialLog(
        t=np.arange(3) * 1e-3,
        q=q,
        v=np.zeros_like(q),
        q_cmd=q_cmd,
        status=np.zeros((3, 4)),
        fixture_errors=np.zeros((3, 4)),
        goal_errors=np.zeros((3, 1)),
        user_input=zeros6,
        input_valid=np.ones(3),
        phase=np.zeros(3),
        twist=zeros6,
        intent=zeros6,
        tremor=zeros6,
    )
    m = task.metrics(log, kinematics)
    tip = [kinematics(task.tip, x).p_WF for x in q]
    expected = task.curve.distances(np.array(tip)) * 1e3
    assert m["tip_path_error"].values[0] == pytest.approx(0.0, abs=1e-6)
    assert m["tip_path_error"].values[1] == pytest.approx(0.05, abs=1e-4)
    np.testing.assert_allclose(m["tip_path_error"].values, expected)
    np.testing.assert_allclose(m["tool_perpendicular_error"].values, [0, 0, 0.3], atol=1e-9)
    np.testing.assert_allclose(m["tracking_lag"].values, 0.02, rtol=1e-6)
    assert m["path_progress"].values[0] == pytest.approx(
        task.curve.arc_length(task.curve.closest(tip[2]).parameter) / task.curve.length
    )
    assert m["path_progress"].group == "values" and not m["path_progress"].per_tick
    # Only the third tick is near no turn; none of them is within 3 mm of T1 at 16 mm.
    assert m["turn_path_error"].values.size == 0


def test_a_short_path_is_completed_and_the_tool_held_at_its_end():
    scenario = _scenario(duration=3.0)
    scenario.plant.mode = "kinematic"
    scenario.task.vertices = [[0.0, 0.0], [0.004, 0.0], [0.004, 0.003]]
    scenario.task.sample_spacing = 0.001
    result = RunScenario(scenario, progress=False)
    log = result.logs[0]
    assert log.phase[0] == 0 and log.phase[-1] == 1, "the sequencer moved to hold_at_end"
    assert np.all(np.diff(log.phase) >= 0)
    task = result.simulations[0].task
    kinematics = Kinematics(result.simulations[0].model.plant)
    held = log.q[log.phase == 1]
    tips = np.array([kinematics(task.tip, q).p_WF for q in held[len(held) // 2 :]])
    assert np.max(np.linalg.norm(tips - task.end_W, axis=1)) <= EPS3
    assert result.metrics["values"]["path_progress"]["mean"] >= 0.99
    assert result.metrics["errors"]["tip_path_error"]["max"] <= EPS3 * 1e3


def _bad(**changes):
    scenario = _scenario()
    for key, value in changes.items():
        setattr(scenario.task, key, value)
    return scenario


@pytest.mark.parametrize(
    "changes, message",
    [
        (
            {"shaft_offset": 0.03},
            "field 'task.shaft_offset': 0.03 m, but the task frames 'tool_tip' and "
            "'tool_shaft' are 0.05 m apart (more than task.tolerance, 0.0001 m, off)",
        ),
        (  # 0.5 mm off: the shaft's VF3 would start, and stay, beyond its 0.1 mm
            {"shaft_offset": 0.0505},
            "field 'task.shaft_offset': 0.0505 m, but the task frames 'tool_tip' and "
            "'tool_shaft' are 0.05 m apart (more than task.tolerance, 0.0001 m, off)",
        ),
        (
            {"vertices": [[0.01, 0.0], [0.02, 0.0], [0.02, 0.01]]},
            "field 'task.vertices': the tool tip starts 10 mm from the path's start (at most "
            "2 mm); move the phantom or the vertices so that the path starts at the tip, "
            "[0.0, 0.0, 0.29] m in world",
        ),
        (  # in reverse: the tip on the path, at its end; it had been "done" at once
            {"vertices": [[0.01, 0.0], [0.01, 0.005], [0.0, 0.0]]},
            "field 'task.vertices': the tool tip starts 10 mm from the path's start (at most "
            "2 mm) (it is on the path, but not at its start: are the points in order?); move "
            "the phantom or the vertices so that the path starts at the tip, [0.0, 0.0, 0.29] "
            "m in world",
        ),
        (
            {"vertices": [[0.0, 0.0], [0.0, 0.0], [0.01, 0.0]]},
            "field 'task.vertices': vertices 0 and 1 coincide",
        ),
        (
            {"vertices": [[0.0, 0.0], [0.004, 0.0]]},
            "field 'task.vertices': the path is cut into 3 samples, 0.002 m apart, and a "
            "degree-5 b-spline needs at least 6; lower task.sample_spacing or task.degree",
        ),
    ],
)
def test_bad_task_settings_are_explained(changes, message):
    with pytest.raises(ScenarioError) as info:
        build_task(_bad(**changes))
    assert str(info.value) == message


def test_bad_config_values_name_the_field(tmp_path):
    text = (DIAGRAMS_DIR / "path_following.yaml").read_text()
    cases = {
        "  shaft_frame: tool_shaft\n": (
            "  shaft_frame: tool_tip\n",
            "field 'task.shaft_frame': must differ from task.tip_frame",
        ),
        "  sample_spacing: 0.002 ": ("  sample_spacing: -1 ", "field 'task.sample_spacing'"),
        "    - [0.013, 0.021]\n": ("    - [0.013]\n", "field 'task.vertices[4]': must be 2"),
        "[0.013, 0.021]\n": (
            "[1000.0, 0.021]\n",  # in mm, not m: a path of 1 km
            "field 'task.vertices': the path is 2000 m long, more than 10 m",
        ),
        "- [0.013, 0.021]\n": (
            "- [0.013, 1.0e308]\n",
            "field 'task.vertices[4]': must be 2 finite numbers of magnitude ≤ 1e",
        ),
        "  plane_frame: surface\n": ("  plane_frame: nowhere\n", "field 'task.plane_frame'"),
        "  degree: 5\n": ("  degree: 9\n", "field 'task.degree': must be an integer from 1 to 7"),
    }
    for old, (new, message) in cases.items():
        assert old in text, old
        path = tmp_path / "bad.yaml"
        path.write_text(text.replace(old, new))
        with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
            build_task(LoadScenario(path))


def test_visuals_draw_c1_c2_the_plane_and_the_turns(steady_hand):
    task, _ = steady_hand
    visuals = {v.name: v for v in task.visuals()}
    assert {"plane", "c1", "c2", "turn_0", "turn_3"} <= set(visuals)
    c1, c2 = visuals["c1"].points, visuals["c2"].points
    np.testing.assert_allclose(c2 - c1, np.tile([0, 0, 0.05 - 1e-4], (len(c1), 1)), atol=1e-12)
    assert np.max(task.curve.distances(c1 - [0, 0, 1e-4])) < 1e-9
    np.testing.assert_allclose(visuals["plane"].direction, task.normal_W)


def test_figures_are_written(runs, tmp_path):
    from PIL import Image

    first = runs[1e-3]
    sim = first.simulations[0]
    kinematics = Kinematics(sim.model.plant)
    sim.task.plot(first.logs, kinematics, tmp_path / "fig_22_5.png")
    study = {h: r.logs for h, r in runs.items()}
    plot_loop_period_study(sim.task, study, kinematics, tmp_path / "fig_22_6.png")
    for name, width in (("fig_22_5.png", 1400), ("fig_22_6.png", 1900)):
        with Image.open(tmp_path / name) as image:
            assert image.width >= width, name


@pytest.mark.parametrize("upright", [True, False])
def test_upright_keeps_a_fast_push_within_eps3_at_the_first_turn(upright):
    # At 50 mm/s (the Steady Hand's stage speed) the two VF3 alone let the tool tilt along the
    # path, and the 90° turn turns that tilt into an error across the new tangent (no speed
    # cap here: the VF2's effect alone).
    settings = ["task.push_speed=0.05", f"task.upright={upright}", "task.turn_acceleration=.inf"]
    scenario = _scenario(duration=0.6, settings=settings)
    scenario.plant.mode = "kinematic"
    result = RunScenario(scenario, progress=False)
    errors = result.metrics["errors"]
    assert result.metrics["values"]["path_progress"]["mean"] > 16.2 / 67  # past the turn
    if upright:
        assert errors["fixture.shaft_on_c2"]["max"] <= EPS3 * 1e3
        assert errors["tool_perpendicular_error"]["max"] <= math.degrees(
            math.atan(2 * EPS3 / 0.05)
        )
    else:
        assert "fixture.tool_upright" not in errors
        assert errors["fixture.shaft_on_c2"]["max"] > 2 * EPS3 * 1e3


def test_without_the_vf2_the_shaft_point_is_capped_as_the_tip():
    # Else the shaft ran ahead of a capped tip: at 50 mm/s the tool tilted 2.1° and the shaft
    # went 1.7 mm beyond ε₃, against 0.5 mm with no cap at all.
    scenario = _scenario(duration=2.0, settings=["task.push_speed=0.05", "task.upright=false"])
    task, _ = build_task(scenario)
    caps = [f for f in task.phases()[0].fixtures if type(f).__name__ == "SlowAtTurns"]
    assert [(f.name, f.frame.name) for f in caps] == [
        ("slow_at_turns", "tool_tip"),
        ("shaft_slow_at_turns", "tool_shaft"),
    ]
    assert all(f.line is task.tip_line for f in caps)
    scenario.plant.mode = "kinematic"
    errors = RunScenario(scenario, progress=False).metrics["errors"]
    assert errors["tool_perpendicular_error"]["max"] < 0.7  # deg: the VF3 alone's 0.47–0.58°
    assert errors["fixture.shaft_on_c2"]["max"] < 0.5  # mm: the VF3 alone's 0.38–0.39


@pytest.mark.parametrize("capped", [True, False])
def test_slow_at_turns_keeps_a_fast_push_within_eps3_on_the_dynamic_plant(capped):
    # The PD servo lags a set-point that turns at 50 mm/s through the 135° turns (0.1 mm radius):
    # capping the speed by the curvature keeps the tip, not only its command, within ε₃.
    cap = "1.0" if capped else ".inf"
    settings = ["task.push_speed=0.05", f"task.turn_acceleration={cap}"]
    result = RunScenario(_scenario(duration=1.4, settings=settings), progress=False)
    errors = result.metrics["errors"]
    assert result.metrics["values"]["path_progress"]["mean"] > 54 / 67  # past the last turn
    names = result.logs[0].meta["fixtures"]
    assert ("slow_at_turns" in names) == capped
    if capped:
        assert errors["tip_path_error"]["max"] <= EPS3 * 1e3
    else:
        assert errors["tip_path_error"]["max"] > 1.5 * EPS3 * 1e3


def test_slow_at_turns_caps_each_step_along_the_tangent(steady_hand):
    task, model = steady_hand
    scenario = _scenario(duration=1.2, settings=["task.push_speed=0.05"])
    scenario.plant.mode = "kinematic"
    log = RunScenario(scenario, progress=False).logs[0]
    slow = next(f for f in task.phases()[0].fixtures if f.name == "slow_at_turns")
    kinematics = Kinematics(model.plant)
    p = np.array([kinematics(task.tip, q).p_WF for q in log.q])
    u = task.curve.closest_parameters(p[:-1])
    along = np.einsum("ij,ij->i", task.curve.tangents(u), np.diff(p, axis=0))
    limit = np.array([slow.speed_limit(x) for x in u]) * scenario.control_period
    # The kinematic robot is its command: each step within the cap (and the linearisation's
    # second order), and the cap met at the turns.
    assert np.all(along <= limit * 1.01 + 1e-9)
    assert np.any(along > 0.98 * limit) and limit.min() < 0.02 * scenario.control_period


@pytest.mark.parametrize("value", ["0", "-1", ".nan", "1e9", "1e-9"])
def test_a_turn_acceleration_out_of_range_is_refused(value):
    with pytest.raises(
        ScenarioError, match=r"task.turn_acceleration.*\[0.001, 1000\] m/s², or .inf"
    ):
        _scenario(settings=[f"task.turn_acceleration={value}"])


def test_no_speed_cap_with_an_infinite_turn_acceleration():
    task, _ = build_task(_scenario(settings=["task.turn_acceleration=.inf"]))
    assert "slow_at_turns" not in [f.name for f in task.phases()[0].fixtures]


def test_a_tip_frame_whose_axis_is_not_the_tools_is_refused_when_upright():
    scenario = _scenario()
    scenario.task_frames[0].axis = [1.0, 0.0, 0.0]  # sideways: the VF2 could never hold it
    with pytest.raises(ScenarioError, match=r"'task.upright': the tool tip frame 'tool_tip''s "):
        build_task(scenario)
    scenario.task.upright = False
    task, _ = build_task(scenario)
    assert "tool_upright" not in [f.name for f in task.phases()[0].fixtures]


def test_a_path_whose_end_lies_by_its_first_leg_is_done_only_at_its_end():
    # A U-turn ending 0.3 mm beside its first leg: by straight-line distance to the end, the
    # tip passing there (at 9.7 of 40 mm, 1.9 s) had been "done", then dragged across to it.
    vertices = "[[0, 0], [0.02, 0], [0.02, 0.005], [0.01, 0.005], [0.01, 0.0003]]"
    scenario = _scenario(duration=2.4, settings=[f"task.vertices={vertices}"])
    scenario.plant.mode = "kinematic"
    result = RunScenario(scenario, progress=False)
    log = result.logs[0]
    assert np.all(log.phase == 0), f"done at {log.t[np.argmax(log.phase > 0)]:.3f} s"
    assert 0.25 < result.metrics["values"]["path_progress"]["mean"] < 0.32  # 2.4 s at 5 mm/s


def test_at_150_ms_the_tip_brakes_into_the_end_of_the_path():
    # A straight 20 mm path at 50 mm/s: one 7.5 mm step had carried the tip 1.2 mm past the end,
    # along the last tangent (the VF3 still "on" its line), where it stayed: progress 1.0, no
    # hold, nothing beyond tolerance, and a tip 2.3 mm from C₁.
    settings = ["task.vertices=[[0, 0], [0.02, 0]]", "task.push_speed=0.05"]
    scenario = _scenario("path_following_150ms", duration=3.0, settings=settings)
    scenario.plant.mode = "kinematic"
    result = RunScenario(scenario, progress=False)
    task = result.simulations[0].task
    log = result.logs[0]
    assert np.any(log.phase == 1), "the path was done"
    geometry = task.evaluate(log, Kinematics(result.simulations[0].model.plant))
    past = (geometry["p_tip"] - task.end_W) @ task.curve.tangent(task.curve.end)
    assert past.max() < 1e-5  # m: never past the end by more than the end speed's step
    assert geometry["arc"].max() > task.curve.length - task.config.end_threshold
    assert result.metrics["errors"]["tip_path_error"]["max"] < 0.1  # mm


def test_a_path_far_from_its_typed_segments_is_warned_of(caplog):
    # The samples at the vertices alone, through a cubic: C₁ bulges 6.3 mm off the drawn shape,
    # which the tip follows within microns, every error reading small.
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        build_task(_scenario())
        assert not caplog.records  # the default path: its corners 0.18 mm out
        build_task(_scenario(settings=["task.sample_spacing=0.1", "task.degree=3"]))
    (record,) = caplog.records
    assert "departs from the typed segments by up to 6.28 mm" in record.getMessage()
    assert "task.sample_spacing (now 0.1 m)" in record.getMessage()
