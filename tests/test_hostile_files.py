"""Hostile and broken scenario and model files (issue 9): refused with one line, never run.

Beyond the table of tests/test_scenario.py: wrong types and unknown keys at every level,
absurd numbers, deep nesting, a huge file, binary junk, non-UTF-8 text, alias bombs
("billion laughs"), ``!!python/...`` tags, ``package://`` URLs that escape, missing or broken
model files and models without the named frames, and damaged or foreign log files. Each must
raise a :class:`~vf_drake.errors.VfDrakeError` whose message is one line naming the file (and
the field), and ``vf-drake simulate`` must print that line alone and exit with status 2.
"""

import logging
import subprocess
import sys
import textwrap
import zipfile

import numpy as np
import pytest

from vf_drake.cli import main
from vf_drake.diagram import BuildSimulation
from vf_drake.errors import ModelError, ScenarioError, VfDrakeError
from vf_drake.logs import LoadLogs
from vf_drake.scenario import MAX_SCENARIO_BYTES, LoadScenario

TIP = "task_frames: [{name: tip, frame: tool_tip}]\n"
FIXTURE = "{type: StayOnPoint, name: hold, frame: tip}"
TASK = TIP + f"task: !FixtureListTask {{fixtures: [{FIXTURE}]}}\n"


def _bomb(field: str) -> str:
    """A billion laughs (10⁹ leaves from 9 anchors) as the value of ``field``."""
    levels = ["&a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for i in range(1, 9):
        levels.append(f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    return f"{field}: [" + ", ".join(levels) + "]\n"


#: (id, file text, the field (or reason) the one-line message must contain) — refused on load.
REFUSED_ON_LOAD = [
    # Wrong types.
    ("period_string", "control_period: fast\n", "field 'control_period': expected a number"),
    ("period_bool", "control_period: true\n", "field 'control_period': expected a number"),
    ("trials_float", "trials: 1.5\n", "field 'trials': expected an integer; got 1.5"),
    ("robot_list", "robot: [1, 2]\n", "field 'robot': expected a mapping of RobotConfig"),
    ("robot_null", "robot: null\n", "field 'robot': expected a mapping of RobotConfig"),
    ("frames_mapping", "task_frames: {a: 1}\n", "field 'task_frames': expected a list"),
    (
        "task_without_its_tag",
        "task: {tip_frame: tool_tip, pivot: [0, 0, 0.29], direction: [0, 0, -1]}\n",
        "field 'task.tip_frame': unknown field of FixtureListTask; valid choices: 'fixtures', "
        "'command_frame', 'velocity', 'angular_velocity' or 'reverse_period' (untagged, a "
        "mapping here is a FixtureListTask; for another type give its tag: '!VirtualRcmTask')",
    ),
    (
        "joint_string",
        "robot: {initial_positions: {stage_x: far}}\n",
        "field 'robot.initial_positions.stage_x': expected a number; got 'far'",
    ),
    (
        "gravity_number",
        "plant: {gravity_compensation: 3}\n",
        "field 'plant.gravity_compensation': expected true or false; got 3",
    ),
    (
        "axis_scalar",
        "task_frames: [{name: tip, frame: tool_tip, axis: 1}]\n",
        "field 'task_frames[0].axis': expected a list; got 1",
    ),
    ("top_list", "- 1\n- 2\n", "field '(top level)': expected a mapping of Scenario"),
    ("top_scalar", "hello\n", "field '(top level)': expected a mapping of Scenario"),
    ("empty", "", "the file holds no settings"),
    ("comments_only", "# nothing here\n", "the file holds no settings"),
    # Unknown keys at every level.
    ("unknown_top", "robto: {}\n", "field 'robto': unknown field of Scenario"),
    ("unknown_robot", "robot: {modle: x}\n", "field 'robot.modle': unknown field of RobotConfig"),
    ("unknown_tool", "tool: {bdy: tool}\n", "field 'tool.bdy': unknown field of ToolConfig"),
    (
        "unknown_phantom",
        "phantoms: {skin: {poze: {}}}\n",
        "field 'phantoms.skin.poze': unknown field of PhantomConfig",
    ),
    (
        "unknown_pose",
        "robot: {base_pose: {translaton: [0, 0, 0]}}\n",
        "field 'robot.base_pose.translaton': unknown field",
    ),
    (
        "unknown_task_frame",
        "task_frames: [{name: tip, frmae: tool_tip}]\n",
        "field 'task_frames[0].frmae': unknown field of TaskFrameConfig",
    ),
    ("unknown_pd", "plant: {pd: {kp: 1}}\n", "field 'plant.pd.kp': unknown field of PdGains"),
    (
        "unknown_force",
        "input: {force: {gain: 1}}\n",
        "field 'input.force.gain': unknown field of ForceSensorConfig",
    ),
    (
        "unknown_surgeon",
        "surgeon: {sped: 1}\n",
        "field 'surgeon.sped': unknown field of SurgeonConfig",
    ),
    (
        "unknown_safety",
        "safety: {max_speed: 1}\n",
        "field 'safety.max_speed': unknown field of SafetyLimits",
    ),
    (
        "unknown_task_key",
        TIP + "task: !FixtureListTask {fixturez: []}\n",
        "field 'task.fixturez': unknown field of FixtureListTask",
    ),
    (
        "unknown_fixture_key",
        TIP + "task: !FixtureListTask {fixtures: [{type: StayOnPoint, name: p, tolrance: 1}]}\n",
        "field 'task.fixtures[0].tolrance': unknown field of FixtureConfig",
    ),
    # Absurd numbers.
    ("period_huge", "control_period: 1.0e308\n", "field 'control_period': must be ≤ 1"),
    ("period_negative", "control_period: -0.001\n", "field 'control_period': must be a finite"),
    ("period_minus_zero", "control_period: -0.0\n", "field 'control_period': must be a finite"),
    ("period_nan", "control_period: .nan\n", "field 'control_period': must be a finite"),
    ("duration_inf", "duration: .inf\n", "field 'duration': must be a finite number > 0"),
    ("duration_minus_inf", "duration: -.inf\n", "field 'duration': must be a finite number > 0"),
    ("trials_huge", "trials: 100000000\n", "field 'trials': must be an integer from 1 to 1000"),
    (
        "seed_negative",
        "seed: -1\n",
        "field 'seed': must be an integer from 0 to 4294967295; got -1",
    ),
    ("time_step_zero", "plant: {time_step: 0}\n", "field 'plant.time_step': must be a finite"),
    (
        "depth_amplitude_huge",
        "task_frames: [{name: tool_tip, frame: tool_tip}]\n"
        "task: !TrocarTask {depth_amplitude: 1.0e308}\n",
        "field 'task.depth_amplitude': must be ≤ 0.1; got 1e+308",
    ),
    (
        "path_period_tiny",
        "task_frames: [{name: tool_tip, frame: tool_tip}]\n"
        "task: !TrocarTask {path_period: 1.0e-300}\n",
        "field 'task.path_period': must be ≥ 1e-05",  # before: every tick held, non-finite
    ),
    (
        "reverse_period_tiny",
        TIP + f"task: !FixtureListTask {{fixtures: [{FIXTURE}], reverse_period: 1.0e-300}}\n",
        "field 'task.reverse_period': must be 0 (never) or ≥ 1e-05",
    ),
    # Positive but so short that the run would step without end (a fuzzed run hung).
    ("period_tiny", "control_period: 1.0e-300\n", "field 'control_period': must be ≥ 1e-05"),
    ("time_step_tiny", "plant: {time_step: 1.0e-9}\n", "field 'plant.time_step': must be ≥ 1e-06"),
    (
        "sample_period_tiny",
        "input: {force: {sample_period: 1.0e-300}}\n",
        "field 'input.force.sample_period': must be ≥ 1e-05",
    ),
    (
        "poll_period_tiny",
        "input: {joystick: {poll_period: 1.0e-300}}\n",
        "field 'input.joystick.poll_period': must be ≥ 1e-05",
    ),
    (
        "rate_scale_huge",
        "robot: {rate_scale: 1.0e308}\n",
        "field 'robot.rate_scale': must be ≤ 1",
    ),
    ("gain_negative", "plant: {pd: {revolute_kp: -5}}\n", "field 'plant.pd.revolute_kp'"),
    ("bound_tolerance_nan", "safety: {bound_tolerance: .nan}\n", "field 'safety.bound_tolerance'"),
    ("late_factor_negative", "safety: {late_tick_factor: -1}\n", "'safety.late_tick_factor'"),
    ("jump_factor_inf", "safety: {max_joint_jump_factor: .inf}\n", "max_joint_jump_factor"),
    ("joint_inf", "robot: {initial_positions: {stage_x: .inf}}\n", "initial_positions.stage_x"),
    ("sample_period_zero", "input: {force: {sample_period: 0}}\n", "'input.force.sample_period'"),
    ("surgeon_speed_nan", "surgeon: {speed: .nan}\n", "field 'surgeon.speed'"),
    # Finite but absurd where a field names no bound of its own (a math domain error before).
    (
        "wobble_hz_huge",
        "surgeon: {wobble_hz: 1.0e308}\n",
        "field 'surgeon.wobble_hz': must be ≤ 1e+06; got 1e+308",
    ),
    (
        "drift_huge",
        "surgeon: {drift_speed: 1.0e300}\n",
        "field 'surgeon.drift_speed': must be ≤ 1e+06",
    ),
    (
        "input_speed_huge",
        "safety: {max_input_speed: 1.0e308}\n",
        "field 'safety.max_input_speed': must be ≤ 1e+06",
    ),
    (
        "axis_huge",
        "task_frames: [{name: t, frame: tool_tip, axis: [0, 0, 1.0e308]}]\n",
        "field 'task_frames[0].axis': must be 3 finite numbers of magnitude ≤ 1e+06",
    ),
    # Poses: a finite but absurd number, NaN, a random distribution, another base frame.
    (
        "base_pose_huge",
        "robot: {base_pose: {translation: [0, 0, 1.0e308]}}\n",
        "field 'robot.base_pose.translation': must be 3 finite numbers of magnitude ≤ 1e+06",
    ),
    (
        "phantom_rotation_nan",
        "phantoms: {skin: {pose: {rotation: !Rpy {deg: [.nan, 0, 0]}}}}\n",
        "field 'phantoms.skin.pose.rotation.deg': must be 3 finite numbers",
    ),
    (
        "phantom_axis_zero",
        "phantoms: {skin: {pose: {rotation: !AngleAxis {angle_deg: 5, axis: [0, 0, 0]}}}}\n",
        "field 'phantoms.skin.pose.rotation.axis': must not be the zero vector",
    ),
    (
        "base_pose_random",
        "robot: {base_pose: {rotation: !Uniform {}}}\n",
        "field 'robot.base_pose': must be a fixed pose (a random distribution is not supported)",
    ),
    (
        "base_pose_other_frame",
        "robot: {base_pose: {base_frame: table}}\n",
        "field 'robot.base_pose.base_frame': poses are given in the world frame; 'table'",
    ),
    (
        "offset_nan",
        "task_frames: [{name: t, frame: tool_tip, offset: {translation: [0, .nan, 0]}}]\n",
        "field 'task_frames[0].offset.translation': must be 3 finite numbers",
    ),
    ("axis_zero", "task_frames: [{name: t, frame: tool_tip, axis: [0, 0, 0]}]\n", "axis'"),
    # Deep nesting, alias bombs and executable tags.
    ("nested_lists", "name: " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
    ("nested_maps", "name: " + "{a: " * 3000 + "1" + "}" * 3000 + "\n", "nested too deeply"),
    ("laughs_top", _bomb("lol"), "field 'lol': unknown field of Scenario"),
    ("laughs_string", _bomb("description"), "field 'description': expected a string"),
    ("laughs_vector", TIP + "task: !FixtureListTask\n  " + _bomb("velocity"), "task.velocity"),
    ("python_apply", "name: !!python/object/apply:os.system ['echo pwned']\n", "not valid YAML"),
    ("python_name", "name: !!python/name:os.system\n", "not valid YAML"),
    ("python_new", "name: !!python/object/new:os.system [echo pwned]\n", "not valid YAML"),
    ("unknown_tag", "task: !Exec {cmd: ls}\n", "field 'task': unknown type tag '!Exec'"),
    # A scalar for a variant, which Drake's loader passes to the first type's constructor.
    (
        "task_number",
        TIP + "task: 3\n",
        "field 'task': expected a mapping, of type '!FixtureListTask'",
    ),
    ("task_string", TIP + "task: foo\n", "field 'task': expected a mapping, of type"),
    ("task_list", TIP + "task: [1]\n", "field 'task': expected a mapping, of type"),
    # A number YAML 1.1 reads as a string (Drake's loader parses it) hides no later misfit.
    (
        "exponent_then_bad",
        "plant: {pd: {revolute_kp: 2.0e5}}\nduration: long\n",
        "field 'duration': expected a number; got 'long'",
    ),
    # Model references that escape their package or name no file.
    ("escape_dots", "robot: {model: 'package://vf_drake/../../etc/passwd'}\n", "escapes its"),
    ("escape_absolute", "robot: {model: 'package://vf_drake//etc/passwd'}\n", "escapes its"),
    (
        "escape_encoded",
        "robot: {model: 'package://vf_drake/%2e%2e/%2e%2e/etc/passwd'}\n",
        "field 'robot.model': no model file at 'package://vf_drake/%2e%2e/%2e%2e/etc/passwd'",
    ),
    ("escape_other_package", "tool: {model: 'package://drake/x.sdf'}\n", "unknown package"),
    ("file_url", "robot: {model: 'file:///etc/passwd'}\n", "only package://vf_drake/"),
    ("http_url", "robot: {model: 'https://example.com/a.sdf'}\n", "only package://vf_drake/"),
    ("missing_robot", "robot: {model: missing/robot.sdf}\n", "field 'robot.model': no model file"),
    ("missing_tool", "tool: {model: missing/tool.sdf}\n", "field 'tool.model': no model file"),
    (
        "missing_phantom",
        "phantoms: {skin: {model: package://vf_drake/phantoms/nope.sdf}}\n",
        "field 'phantoms.skin.model': no model file",
    ),
    ("empty_robot", "robot: {model: ''}\n", "field 'robot.model': a model file or package://"),
]


def _write(tmp_path, text, name="hostile.yaml"):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else textwrap.dedent(text).encode())
    return path


def _assert_one_line_naming(error: Exception, path, expected: str):
    message = str(error)
    assert isinstance(error, VfDrakeError), type(error)
    assert "\n" not in message, message
    assert message.startswith(f"{path}: "), message
    assert expected in message, message
    assert len(message) < 600, message


@pytest.mark.parametrize(
    "text, expected", [c[1:] for c in REFUSED_ON_LOAD], ids=[c[0] for c in REFUSED_ON_LOAD]
)
def test_hostile_files_are_refused_on_load_with_one_line(tmp_path, text, expected):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        LoadScenario(path)
    _assert_one_line_naming(info.value, path, expected)


def test_a_huge_file_is_refused_unread(tmp_path):
    path = tmp_path / "huge.yaml"
    with path.open("w") as f:
        f.write("# " + "x" * (MAX_SCENARIO_BYTES + 10) + "\n")
    with pytest.raises(ScenarioError) as info:
        LoadScenario(path)
    _assert_one_line_naming(info.value, path, "a scenario file may be at most 1 MiB")


@pytest.mark.parametrize(
    "data, expected",
    [
        (bytes(range(256)) * 4, "cannot be read ('utf-8' codec can't decode byte 0x80"),
        (b"name: caf\xe9\n", "cannot be read ('utf-8' codec can't decode byte 0xe9"),
        (b"\x00\x01\x02name: x\n", "not valid YAML"),
    ],
    ids=["binary", "latin1", "control_characters"],
)
def test_binary_and_non_utf8_files_are_refused(tmp_path, data, expected):
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        LoadScenario(path)
    _assert_one_line_naming(info.value, path, expected)


def test_yaml_tags_run_no_code(tmp_path):
    marker = tmp_path / "pwned"
    for tag in ("!!python/object/apply:os.system", "!!python/object/new:os.system"):
        path = _write(tmp_path, f"name: {tag} ['touch {marker}']\n")
        with pytest.raises(ScenarioError):
            LoadScenario(path)
    assert not marker.exists()


def test_a_symlink_out_of_the_package_is_refused(tmp_path, monkeypatch):
    import vf_drake.scene as scene

    models = tmp_path / "models"
    (models / "robots").mkdir(parents=True)
    outside = tmp_path / "outside.sdf"
    outside.write_text("<sdf version='1.9'/>")
    (models / "robots" / "arm.sdf").symlink_to(outside)
    monkeypatch.setattr(scene, "MODELS_DIR", models)
    path = _write(tmp_path, "robot: {model: 'package://vf_drake/robots/arm.sdf'}\n")
    with pytest.raises(ScenarioError) as info:
        LoadScenario(path)
    _assert_one_line_naming(info.value, path, "escapes its package folder")


# -------------------------------------------------------------- refused when the scene is built

BROKEN_SDF = "<sdf version='1.9'><model name='broken'><link name='a'></model>"
NOT_A_MODEL = "this is not a robot\n"
#: A one-joint URDF arm whose joint has no velocity limit (URDF makes it optional).
NO_RATES_URDF = """<robot name="arm"><link name="base"/>
<link name="l1"><inertial><mass value="1"/>
<inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="tool_flange"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
<origin xyz="0 0 0.3"/><limit lower="-1" upper="1" effort="1"/></joint>
<joint name="flange" type="fixed"><parent link="l1"/><child link="tool_flange"/></joint>
</robot>"""
RATED_URDF = NO_RATES_URDF.replace('effort="1"', 'effort="1" velocity="1.5"')
NO_FRAMES = (
    "<sdf version='1.9'><model name='blob'><link name='blob'><inertial><mass>1</mass>"
    "</inertial></link></model></sdf>"
)
#: A table top as SDF writes it: a <plane> on a <static> model's link, which MultibodyPlant
#: welds to the world, so SceneGraph moves the half-space with the link (Drake issue #19263).
PLANE_TABLE = (
    "<sdf version='1.9'><model name='table'><static>true</static><link name='top'>"
    "<collision name='floor'><geometry><plane><normal>0 0 1</normal></plane></geometry>"
    "</collision></link></model></sdf>"
)
#: A static box: MultibodyPlant welds its link to the world where the file puts it.
STATIC_BOX = (
    "<sdf version='1.9'><model name='block'><static>true</static><pose>0.3 0 0 0 0 0</pose>"
    "<link name='top'><collision name='box'><geometry><box><size>0.1 0.1 0.1</size></box>"
    "</geometry></collision></link></model></sdf>"
)
#: A tetrahedron whose last face names a vertex it does not have: Drake 1.51's parser warns,
#: then fails an internal check, which pydrake raises as SystemExit.
BAD_FACE_OBJ = "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 9\n"
MESH_PHANTOM = (
    "<sdf version='1.9'><model name='lump'><link name='lump'><collision name='c'><geometry>"
    "<mesh><uri>{}</uri></mesh></geometry></collision></link></model></sdf>"
)
MESH_TOOL_URDF = (
    "<robot name='tool'><link name='tool'><collision><geometry>"
    "<mesh filename='meshes/bad_face.obj'/></geometry></collision></link></robot>"
)

#: (id, {model file name: text}, scenario text, the field the message must name).
REFUSED_ON_BUILD = [
    (
        "obj_face_beyond_its_vertices",
        {"bad_face.obj": BAD_FACE_OBJ, "lump.sdf": MESH_PHANTOM.format("bad_face.obj")},
        "phantoms: {lump: {model: lump.sdf}}\n" + TASK,
        "phantoms.lump.model: 'lump.sdf' does not load: warning: Warning while parsing OBJ",
    ),
    (
        "urdf_obj_face_beyond_its_vertices",
        {"meshes/bad_face.obj": BAD_FACE_OBJ, "tool.urdf": MESH_TOOL_URDF},
        "tool: {model: tool.urdf}\n" + TASK,
        "bad_face.obj' : Vertex indices out of bounds (line 8.)",
    ),
    ("broken_sdf", {"robot.sdf": BROKEN_SDF}, "robot: {model: robot.sdf}\n" + TASK, "robot.model"),
    (
        "not_a_model",
        {"robot.urdf": NOT_A_MODEL},
        "robot: {model: robot.urdf}\n" + TASK,
        "robot.model",
    ),
    (
        "unknown_extension",
        {"robot.txt": BROKEN_SDF},
        "robot: {model: robot.txt}\n" + TASK,
        "robot.model",
    ),
    ("broken_tool", {"tool.sdf": BROKEN_SDF}, "tool: {model: tool.sdf}\n" + TASK, "tool.model"),
    (
        "broken_phantom",
        {"p.sdf": NOT_A_MODEL},
        "phantoms: {skin: {model: p.sdf}}\n" + TASK,
        "phantoms.skin.model",
    ),
    (
        "half_space_phantom",
        {"table.sdf": PLANE_TABLE},
        "phantoms: {table: {model: table.sdf}}\n" + TASK,
        "'table::floor' is not on the world frame",
    ),
    (
        "static_phantom_with_a_pose",
        {"block.sdf": STATIC_BOX},
        "phantoms: {block: {model: block.sdf, pose: {translation: [0, 0, 1]}}}\n" + TASK,
        "phantoms.block: the model 'block.sdf' is already welded to the world by its file",
    ),
    (
        "robot_without_base_frame",
        {"blob.sdf": NO_FRAMES},
        "robot: {model: blob.sdf}\n" + TASK,
        "robot.base_frame: no frame 'base' in model 'blob'",
    ),
    (
        "no_flange_frame",
        {},
        "robot: {flange_frame: wrist}\n" + TASK,
        "robot.flange_frame: no frame 'wrist' in model 'steady_hand'",
    ),
    ("no_tool_body", {}, "tool: {body: handle}\n" + TASK, "tool.body: no frame 'handle'"),
    (
        "no_phantom_body",
        {},
        "phantoms: {skin: {model: package://vf_drake/phantoms/skin_block.sdf, body: lid}}\n"
        + TASK,
        "phantoms.skin.body: no frame 'lid'",
    ),
    (
        "no_task_frame",
        {},
        "task_frames: [{name: tip, frame: needle_tip}]\n"
        f"task: !FixtureListTask {{fixtures: [{FIXTURE}]}}\n",
        "task_frames[0].frame: no body or frame named 'needle_tip' in the plant; valid choices:",
    ),
    (
        "task_frame_on_a_phantom",
        {},
        "phantoms: {skin: {model: package://vf_drake/phantoms/skin_block.sdf}}\n"
        "task_frames: [{name: tip, frame: skin_block}]\n"
        f"task: !FixtureListTask {{fixtures: [{FIXTURE}]}}\n",
        "task_frames[0].frame: 'skin_block' is fixed to the world (no joint moves it)",
    ),
    (
        "no_joint",
        {},
        "robot: {initial_positions: {elbow: 0.1}}\n" + TASK,
        "field 'robot.initial_positions.elbow': no joint 'elbow'; valid choices: 'stage_x'",
    ),
    (
        "joint_past_limit",
        {},
        "robot: {initial_positions: {stage_x: 1.0e300}}\n" + TASK,
        "field 'robot.initial_positions.stage_x': 1e+300 is outside the joint's limits",
    ),
    (
        "negative_tolerance",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: StayOnPoint, name: p, frame: tip, "
        "tolerance: -1}]}\n",
        "field 'task.fixtures[0]': fixture 'p': tolerance must be ≥ 0; got -1.0",
    ),
    (
        "unknown_fixture_type",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: Teleport, name: p, frame: tip}]}\n",
        "field 'task.fixtures[0]': type must be 'StayOnPoint'",
    ),
    (
        "robot_without_rate_limits",
        {"arm.urdf": NO_RATES_URDF},
        "robot: {model: arm.urdf}\n" + TASK,
        "field 'robot': joint limits: every rate limit must be finite and > 0; not so for ['j1'] "
        "(set one in the robot model, or in a scenario's robot.rate_limits)",
    ),
    (  # had replaced the model's 1.5 rad/s, silently
        "rate_limit_above_the_models",
        {"arm.urdf": RATED_URDF},
        "robot: {model: arm.urdf, rate_limits: {j1: 100}}\n" + TASK,
        "field 'robot.rate_limits.j1': 100 for joint 'j1' is above the model's own velocity "
        "limit, 1.5 (rad/s or m/s); a rate limit may only tighten the model's, or give one "
        "where the model has none",
    ),
    (
        "rate_limit_of_no_joint",
        {},
        "robot: {rate_limits: {elbow: 1.0}}\n" + TASK,
        "field 'robot.rate_limits.elbow': no joint 'elbow'; valid choices: 'stage_x'",
    ),
    (
        "approach_time_on_a_ball",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: StayOnPoint, name: p, frame: tip, "
        "approach_time: 0.01}]}\n",
        "field 'task.fixtures[0]': StayOnPoint has no approach_time (its fields: point,",
    ),
    (  # degrees on a distance: read as 87 mm once
        "tolerance_deg_on_a_line",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: MoveAlongLine, name: l, frame: tip, "
        "direction: [1, 0, 0], tolerance_deg: 5}]}\n",
        "field 'task.fixtures[0]': MoveAlongLine has no tolerance_deg (its fields: point, "
        "direction, relative_to, tolerance,",
    ),
    (
        "both_tolerances",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: MaintainDirection, name: d, "
        "frame: tip, tolerance: 0.01, tolerance_deg: 0.5}]}\n",
        "field 'task.fixtures[0]': give tolerance (SI) or tolerance_deg, not both",
    ),
    (  # a plane's band is on_plane_tolerance: tolerance was dropped unread
        "tolerance_on_a_plane",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: StayAbovePlane, name: f, frame: tip, "
        "normal: [0, 0, 1], tolerance: 0.001}]}\n",
        "field 'task.fixtures[0]': StayAbovePlane has no tolerance (its fields: point, normal,",
    ),
    (
        "an_angle_on_a_point",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: StayOnPoint, name: p, frame: tip, "
        "angle_deg: 15, hold_roll: true}]}\n",
        "field 'task.fixtures[0]': StayOnPoint has no angle_deg, hold_roll (its fields:",
    ),
    (  # a field another type reads is refused even at that type's default
        "default_angle_on_a_line",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: MoveAlongLine, name: l, frame: tip, "
        "direction: [1, 0, 0], angle_deg: 90, hold_roll: false}]}\n",
        "field 'task.fixtures[0]': MoveAlongLine has no angle_deg, hold_roll (its fields:",
    ),
    (  # finite, and every tick's solve failed
        "absurd_weight",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: StayAbovePlane, name: f, frame: tip, "
        "normal: [0, 0, 1], weight: 1.0e300}]}\n",
        "field 'task.fixtures[0]': fixture 'f': weight must be ≤ 1e+06; got 1e+300",
    ),
    (
        "absurd_angle",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: MaintainDirection, name: d, "
        "frame: tip, tolerance_deg: 1.0e300}]}\n",
        "field 'task.fixtures[0]': tolerance_deg must be from 0 to 180; got 1e+300",
    ),
    (
        "absurd_capture",
        {},
        TIP + "task: !FixtureListTask {fixtures: [{type: StayOnPoint, name: p, frame: tip, "
        "capture_distance: 1.0e300}]}\n",
        "field 'task.fixtures[0]': fixture 'p': capture_distance must be ≤ 1e+06",
    ),
]


def _scene_files(tmp_path, models, scenario_text):
    for name, text in models.items():
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text(text)
    return _write(tmp_path, scenario_text)


@pytest.mark.parametrize(
    "models, text, expected",
    [c[1:] for c in REFUSED_ON_BUILD],
    ids=[c[0] for c in REFUSED_ON_BUILD],
)
def test_broken_models_and_missing_frames_are_refused_when_built(tmp_path, models, text, expected):
    path = _scene_files(tmp_path, models, text)
    with pytest.raises((ModelError, ScenarioError)) as info:
        BuildSimulation(LoadScenario(path))
    message = str(info.value)
    assert "\n" not in message and expected in message, message
    # The library names the file for every scene error (the CLI, below, for every error).
    if isinstance(info.value, ModelError) or "initial_positions" in expected:
        assert message.startswith(f"{path.resolve()}: "), message


def test_what_drake_warns_of_while_a_model_loads_still_reaches_its_log(tmp_path, caplog):
    """The parser's log is held while a model loads (to name the cause if it fails), then
    passed on: here a face of two vertices, which tinyobjloader skips."""
    degenerate = BAD_FACE_OBJ.replace("f 2 3 9", "f 2 3")
    path = _scene_files(
        tmp_path,
        {"two.obj": degenerate, "lump.sdf": MESH_PHANTOM.format("two.obj")},
        "phantoms: {lump: {model: lump.sdf}}\n" + TASK,
    )
    with caplog.at_level(logging.WARNING, logger="drake"):
        BuildSimulation(LoadScenario(path))
    assert any("Degenerated face" in r.getMessage() for r in caplog.records), caplog.records


def test_a_static_phantom_without_a_pose_stays_where_its_file_puts_it(tmp_path):
    path = _scene_files(
        tmp_path, {"block.sdf": STATIC_BOX}, "phantoms: {block: {model: block.sdf}}\n" + TASK
    )
    model = BuildSimulation(LoadScenario(path)).model
    plant = model.plant
    X_WB = plant.EvalBodyPoseInWorld(plant.CreateDefaultContext(), plant.GetBodyByName("top"))
    assert list(X_WB.translation()) == [0.3, 0.0, 0.0]


@pytest.mark.parametrize(
    "model", [NO_RATES_URDF, RATED_URDF], ids=["model_without_rate_limits", "below_the_models"]
)
def test_a_scenarios_rate_limit_gives_or_tightens_the_models(tmp_path, model):
    path = _scene_files(
        tmp_path,
        {"arm.urdf": model},
        "robot: {model: arm.urdf, rate_limits: {j1: 0.5}}\n" + TASK,
    )
    controller = BuildSimulation(LoadScenario(path)).controller
    assert list(controller.problem.joint_limits.rate) == [0.5]


# ----------------------------------------------------------------------------------- the CLI

CLI_CASES = [(c[0], {}, c[1], c[2]) for c in REFUSED_ON_LOAD] + REFUSED_ON_BUILD


@pytest.mark.parametrize(
    "models, text, expected", [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES]
)
def test_the_cli_prints_one_line_naming_the_file_and_exits_2(
    tmp_path, capsys, models, text, expected
):
    path = _scene_files(tmp_path, models, text)
    code = main(["simulate", str(path), "--quiet"])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"vf-drake: error: {path}") or lines[0].startswith(
        f"vf-drake: error: {path.resolve()}"
    ), lines[0]
    assert expected in lines[0]
    assert captured.out == ""


@pytest.mark.parametrize(
    "text",
    [_bomb("description"), "name: " + "[" * 5000 + "]" * 5000 + "\n", BROKEN_SDF],
    ids=["laughs", "nested", "sdf_as_scenario"],
)
def test_a_real_process_prints_no_traceback(tmp_path, text):
    path = _write(tmp_path, text)
    run = subprocess.run(
        [sys.executable, "-m", "vf_drake.cli", "simulate", str(path)],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert run.stderr.startswith(f"vf-drake: error: {path}: ")


@pytest.fixture(scope="module")
def a_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "run.npz"
    assert (
        main(["simulate", "virtual_rcm", "--duration", "0.02", "--quiet", "--log", str(path)]) == 0
    )
    return path


def _damaged_logs(a_log, folder):
    """Files that are not whole vf_drake logs, by what is wrong with them."""
    truncated = folder / "truncated.npz"
    truncated.write_bytes(a_log.read_bytes()[:3000])
    text = folder / "text.npz"
    text.write_text("not a log\n")
    foreign = folder / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    member_lost = folder / "member_lost.npz"
    with zipfile.ZipFile(a_log) as source, zipfile.ZipFile(member_lost, "w") as copy:
        for name in source.namelist():
            if not name.startswith("trial0.q."):
                copy.writestr(name, source.read(name))
    lone_array = folder / "lone_array.npy"
    np.save(lone_array, np.zeros(3))
    return {
        "lone_array": (lone_array, "not a vf_drake log (one array, not an .npz archive)"),
        "truncated": (truncated, "not a readable vf_drake log (BadZipFile"),
        "text": (text, "not a readable vf_drake log (ValueError"),
        "foreign": (foreign, "not a vf_drake log (it holds no trials)"),
        "member_lost": (member_lost, "not a readable vf_drake log (KeyError: 'trial0.q"),
        "missing": (folder / "none.npz", "no such log file"),
    }


@pytest.mark.parametrize(
    "case", ["lone_array", "truncated", "text", "foreign", "member_lost", "missing"]
)
def test_a_damaged_or_foreign_log_is_a_one_line_error(a_log, tmp_path, case):
    path, message = _damaged_logs(a_log, tmp_path)[case]
    with pytest.raises(VfDrakeError) as e:
        LoadLogs(path)
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value)
    assert "\n" not in str(e.value)
    assert len(LoadLogs(a_log)) == 1  # the whole log still reads
