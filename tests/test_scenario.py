"""Scenario files: typed loading, and a clear one-line error for every kind of bad file."""

import textwrap

import pytest

from vf_drake import ScenarioError
from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.scenario import LoadScenario, Scenario
from vf_drake.tasks.virtual_rcm import VirtualRcmTask

from mixed_arm import mixed_arm_sdf

MINIMAL_TASK = """
task_frames: [{name: tip, frame: tool_tip}]
task: !FixtureListTask {fixtures: [{type: StayOnPoint, name: hold, frame: tip}]}
"""


def _write(tmp_path, text, name="scenario.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_shipped_scenarios_load_into_typed_dataclasses():
    paths = sorted(DIAGRAMS_DIR.glob("*.yaml"))
    assert paths
    for path in paths:
        scenario = LoadScenario(path)
        assert isinstance(scenario, Scenario)
        assert scenario.name == path.stem
        assert scenario.description, f"{path.name} needs a one-line description"


def test_virtual_rcm_values_are_read_in_si():
    scenario = LoadScenario(DIAGRAMS_DIR / "virtual_rcm.yaml")
    assert isinstance(scenario.task, VirtualRcmTask)
    assert scenario.task.tolerance == pytest.approx(1e-4)
    assert scenario.control_period == pytest.approx(1e-3)


def test_overrides_replace_top_level_fields():
    scenario = LoadScenario(DIAGRAMS_DIR / "virtual_rcm.yaml", duration=0.5, seed=None)
    assert scenario.duration == 0.5 and scenario.seed == 0


BAD_FILES = [
    (
        "control_period: -0.001\n",
        "field 'control_period': must be a finite number > 0; got -0.001",
    ),
    ("control_period: .nan\n", "field 'control_period': must be a finite number > 0; got nan"),
    (
        "control_period: 0.001\nplant: {time_step: 0.01}\n",
        "field 'plant.time_step': 0.01 s is longer than control_period (0.001 s)",
    ),
    ("duration: 1.0e12\n", "field 'duration': must be ≤ 86400; got 1000000000000.0"),
    ("trials: 0\n", "field 'trials': must be an integer from 1 to 1000; got 0"),
    ("robto: {}\n", "field 'robto': unknown field of Scenario; valid choices: 'name'"),
    (
        "plant: {mode: quantum}\n",
        "field 'plant.mode': must be 'kinematic', 'dynamic' or 'lcm'; got 'quantum'",
    ),
    (
        "plant: {lcm_url: 'udp://239.255.76.67:7667'}\n",
        "field 'plant.lcm_url': its scheme must be 'udpm', 'mpudpm', 'memq', 'file' or 'tcpq'",
    ),
    (
        "plant: {lcm_url: 'udpm://239.255.76.67:99999'}\n",
        "field 'plant.lcm_url': its port must be given, from 1 to 65535",
    ),
    (
        "plant: {lcm_url: 'udpm://10.0.0.1:7667?ttl=0'}\n",
        "field 'plant.lcm_url': its host must be an IPv4 multicast address",
    ),
    (
        "plant: {lcm_url: 'udpm://239.255.76.67:7667?ttl=-1'}\n",
        "field 'plant.lcm_url': its ttl must be an integer from 0 to 255",
    ),
    (
        "plant: {lcm_url: 'udpm://239.255.76.67:7667?tll=0'}\n",
        "field 'plant.lcm_url': its option 'tll' must be 'ttl' or 'recv_buf_size'",
    ),
    ("task: !Nope {}\n", "field 'task': unknown type tag '!Nope'; valid choices:"),
    ("seed: abc\n", "field 'seed': expected an integer; got 'abc'"),
    (
        "task: !VirtualRcmTask {pivot: [0, x, 0]}\n",
        "field 'task.pivot[1]': expected a number; got 'x'",
    ),
    ("name: [unclosed\n", "not valid YAML at line 2"),
    (
        "robot: {model: 'package://vf_drake/../../etc/passwd'}\n",
        "field 'robot.model': 'package://vf_drake/../../etc/passwd' escapes its package folder",
    ),
    (
        "robot: {model: 'package://drake_models/iiwa_description/sdf/iiwa14.sdf'}\n",
        "field 'robot.model': unknown package 'drake_models'",
    ),
    (
        "robot: {model: missing/robot.sdf}\n",
        "field 'robot.model': no model file at 'missing/robot.sdf'",
    ),
    (
        "input: {source: telepathy}\n",
        "field 'input.source': must be 'script', 'force', 'joystick' or",
    ),
    (
        "safety: {max_input_speed: -1}\n",
        "field 'safety.max_input_speed': must be a finite number > 0",
    ),
    ("noise: {encoder: 1.0}\n", "field 'noise.encoder': must be ≤ 0.01; got 1.0"),
    # Divisors: a subnormal value overflowed (a traceback, or a full-scale joystick).
    (
        "surgeon: {drift_time_constant: 1.0e-309}\n",
        "field 'surgeon.drift_time_constant': must be ≥ 0.001; got 1e-309",
    ),
    (
        "input: {master: {scale: 1.0e-309}}\n",
        "field 'input.master.scale': must be ≥ 1e-06; got 1e-309",
    ),
    (
        "input: {joystick: {stick_angle_travel: 5.0e-324}}\n",
        "field 'input.joystick.stick_angle_travel': must be ≥ 1e-06; got 5e-324",
    ),
    ("solver: cplex\n", "field 'solver': must be 'clarabel', 'osqp', 'scs', 'gurobi' or 'mosek'"),
    ("name: !!python/object/apply:os.system ['touch /tmp/vf_drake_pwned']\n", "scenario.yaml: "),
]


@pytest.mark.parametrize("text, message", BAD_FILES, ids=[b[1][:40] for b in BAD_FILES])
def test_bad_files_fail_with_one_line_naming_file_and_field(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        LoadScenario(path)
    text_of_error = str(info.value)
    assert text_of_error.startswith(str(path)), text_of_error
    assert message in text_of_error, text_of_error
    assert "\n" not in text_of_error


def test_yaml_runs_no_code(tmp_path):
    marker = tmp_path / "pwned"
    path = _write(tmp_path, f"name: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(ScenarioError):
        LoadScenario(path)
    assert not marker.exists()


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ScenarioError, match=r"nope.yaml: no such scenario file"):
        LoadScenario(tmp_path / "nope.yaml")


def test_a_users_own_robot_file_loads_by_path_with_frames_by_name(tmp_path):
    from vf_drake.diagram import MakeControlModel

    weld = '<joint name="weld" type="fixed"><parent>world</parent><child>link0</child></joint>'
    (tmp_path / "my_arm.sdf").write_text(mixed_arm_sdf().replace(weld, ""))
    path = _write(
        tmp_path,
        """
        description: my own robot
        robot:
          model: my_arm.sdf
          base_frame: link0
          flange_frame: tool
          initial_positions: {j1: 0.3, j2: 0.05, j3: 0.4, j4: -0.3, j5: 0.05, j6: 0.2, j7: 0.5}
        tool: {model: ""}
        task_frames:
          - {name: tip, frame: tool, offset: {translation: [0, 0, 0.01]}}
        task: !FixtureListTask
          fixtures:
            - {type: StayOnPoint, name: hold, frame: tip}
        """,
    )
    scenario = LoadScenario(path)
    model = MakeControlModel(scenario)
    assert model.plant.num_positions() == 7
    assert model.q0[1] == pytest.approx(0.05)
    assert "tip" in model.task_frames


def test_a_joint_left_at_a_default_outside_its_limits_is_refused(tmp_path):
    from vf_drake.diagram import MakeControlModel

    weld = '<joint name="weld" type="fixed"><parent>world</parent><child>link0</child></joint>'
    limits = "<lower>-0.1</lower><upper>0.3</upper>"
    sdf = mixed_arm_sdf().replace(weld, "")
    assert limits in sdf
    (tmp_path / "my_arm.sdf").write_text(sdf.replace(limits, limits.replace("-0.1", "0.02")))
    path = _write(
        tmp_path,
        """
        robot:
          model: my_arm.sdf
          base_frame: link0
          flange_frame: tool
          initial_positions: {j1: 0.3, j3: 0.4}
        tool: {model: ""}
        task_frames: [{name: tip, frame: tool}]
        task: !FixtureListTask
          fixtures: [{type: StayOnPoint, name: hold, frame: tip}]
        """,
    )
    # j2 (a stage from 0.02 m) is not set, so it would start at the model's default, 0.
    with pytest.raises(
        ScenarioError,
        match=r"outside the joints' limits \(j2 at 0, limits \[0.02, 0.3\]\)",
    ):
        MakeControlModel(LoadScenario(path))


def test_unknown_joint_lists_the_valid_names(tmp_path):
    from vf_drake.diagram import MakeControlModel

    path = _write(tmp_path, "robot: {initial_positions: {elbow: 0.1}}\n" + MINIMAL_TASK)
    with pytest.raises(
        ScenarioError,
        match=r"'robot.initial_positions.elbow': no joint 'elbow'; valid choices: 'stage_x'",
    ):
        MakeControlModel(LoadScenario(path))


def test_initial_position_outside_limits_is_refused(tmp_path):
    from vf_drake.diagram import MakeControlModel

    path = _write(tmp_path, "robot: {initial_positions: {stage_x: 0.5}}\n" + MINIMAL_TASK)
    with pytest.raises(ScenarioError, match=r"0.5 is outside the joint's limits \[-0.05, 0.05\]"):
        MakeControlModel(LoadScenario(path))


@pytest.mark.parametrize(
    "plant, warned",
    [
        ("{mode: kinematic, pacing: sleep}", True),
        ("{mode: dynamic, pacing: sleep}", True),
        ("{mode: lcm, lcm_url: 'udpm://239.255.76.67:7667', pacing: sleep}", False),
        ("{mode: kinematic, pacing: spin}", False),  # its default: nothing to say
        ("{mode: kinematic}", False),
    ],
)
def test_pacing_outside_lcm_mode_is_warned_of_once_on_load(tmp_path, caplog, plant, warned):
    path = _write(tmp_path, f"plant: {plant}\n" + MINIMAL_TASK)
    scenario = LoadScenario(path)
    said = [r.getMessage() for r in caplog.records if "plant.pacing" in r.getMessage()]
    expected = (
        f"{path}: field 'plant.pacing': 'sleep' applies only to plant.mode: lcm; this plant is "
        f"'{scenario.plant.mode}', which ignores it"
    )
    assert said == ([expected] if warned else [])


def test_the_cli_plant_mode_is_the_one_warned_of(monkeypatch, caplog):
    """``--plant lcm`` makes a file's ``pacing`` apply; ``--plant kinematic`` makes it unread."""
    import vf_drake.simulation
    from vf_drake.cli import main

    modes = []

    def stop(scenario, **kwargs):  # the scenario as it would run; no run
        modes.append(scenario.plant.mode)
        raise ScenarioError("stopped before the run")

    monkeypatch.setattr(vf_drake.simulation, "RunScenario", stop)
    argv = ["simulate", "virtual_rcm", "--set", "plant.pacing=sleep", "--set"]
    assert main([*argv, "plant.mode=kinematic", "--plant", "lcm"]) == 2
    assert not [r for r in caplog.records if "plant.pacing" in r.getMessage()]
    assert main([*argv, "plant.mode=lcm", "--plant", "kinematic"]) == 2
    said = [r.getMessage() for r in caplog.records if "plant.pacing" in r.getMessage()]
    assert len(said) == 1 and said[0].endswith("this plant is 'kinematic', which ignores it")
    assert modes == ["lcm", "kinematic"]
