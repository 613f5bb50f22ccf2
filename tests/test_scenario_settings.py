"""``--set FIELD=VALUE``: one scenario field changed from the command line, typed as in a file."""

import numpy as np
import pytest

from vf_drake.cli import DIAGRAMS_DIR, main
from vf_drake.errors import ScenarioError
from vf_drake.logs import LoadLogs
from vf_drake.scenario import CheckScenario, LoadScenario
from vf_drake.scenario_settings import ApplySetting

SINUS = DIAGRAMS_DIR / "sinus_path.yaml"


def test_a_setting_changes_one_field_and_keeps_the_rest():
    scenario = LoadScenario(SINUS)
    changed = ApplySetting(scenario, "task.approach_time=0.02")
    CheckScenario(changed)
    assert type(changed.task).__name__ == "SinusPathTask"  # the task keeps its !Tag type
    assert changed.task.approach_time == 0.02
    assert changed.task.min_distance == scenario.task.min_distance
    assert scenario.task.approach_time == 0.03  # the original is untouched
    assert changed.source_path == scenario.source_path  # relative models still resolve


@pytest.mark.parametrize(
    "setting, read, expected",
    [
        ("plant.pd.revolute_kp=1e4", lambda s: s.plant.pd.revolute_kp, 1e4),
        ("duration=2", lambda s: s.duration, 2.0),
        ("plant.mode=kinematic", lambda s: s.plant.mode, "kinematic"),
        (
            "task.shaft_bodies=[tool, tool_handle]",
            lambda s: s.task.shaft_bodies,
            ["tool", "tool_handle"],
        ),
        (
            "phantoms.sinus.pose={translation: [0, 0, 0.3]}",
            lambda s: s.phantoms["sinus"].pose.translation.tolist(),
            [0, 0, 0.3],
        ),
        (
            "phantoms.sinus.pose={translation: [0, 0, 0.3]}",
            lambda s: s.phantoms["sinus"].model,
            "package://vf_drake/phantoms/sinus_passage.sdf",
        ),
        (  # as in a file: in a flow mapping its "?" had ended the value
            "plant.lcm_url=udpm://239.255.76.67:7667?ttl=0",
            lambda s: s.plant.lcm_url,
            "udpm://239.255.76.67:7667?ttl=0",
        ),
    ],
)
def test_values_are_yaml_typed_as_in_a_file(setting, read, expected):
    assert read(ApplySetting(LoadScenario(SINUS), setting)) == expected


@pytest.mark.parametrize(
    "setting, message",
    [
        ("duration", "write FIELD=VALUE"),
        ("=3", "write FIELD=VALUE"),
        ("task.fixtures.0.tolerance=1", "FIELD names an item of 'task.fixtures', which is not"),
        ("duration=abc", "field 'duration': expected a number; got 'abc'"),
        ("task.aproach_time=1", "field 'task.aproach_time': unknown field of SinusPathTask"),
        ("bogus=1", "field 'bogus': unknown field of Scenario; valid choices: 'name',"),
        ("plant.mode=", "field 'plant.mode': expected a string; got None"),
        ("task=3", "field 'task': expected a mapping, of type '!FixtureListTask', "),
        # The value's own position, not that of the text it is put in.
        ("task.min_distance=[1", "the value is not valid YAML at line 1, column 3: expected"),
    ],
)
def test_a_bad_setting_is_a_one_line_error_naming_it(setting, message):
    with pytest.raises(ScenarioError) as e:
        ApplySetting(LoadScenario(SINUS), setting)
    text = str(e.value)
    assert text.startswith(f"--set {setting!r}: ") and message in text and "\n" not in text


GENERAL = (
    "write FIELD=VALUE with FIELD a dotted field name (e.g. duration=2 or "
    "task.approach_time=0.01); a list is set whole (e.g. --set 'FIELD=[..., ...]')"
)
SUTURING_MANUAL = DIAGRAMS_DIR / "suturing_manual.yaml"


def _Loaded(path):
    """The scenario at ``path``; ``free_task`` is the test suite's own with a fixture list."""
    if path == "free_task":
        from free_task import free_scenario

        return free_scenario()
    return LoadScenario(path)


@pytest.mark.parametrize(
    "path, setting, message",
    [
        (SINUS, "duration", GENERAL),
        (
            "free_task",
            "task.fixtures[0].tolerance_deg=1",
            "FIELD names an item of the list 'task.fixtures', and a list is set whole: write "
            "all its items (e.g. --set 'task.fixtures=[{...}, {...}]')",
        ),
        # A list of numbers is written with its own (the example had been [{...}, ...]).
        (
            SINUS,
            "surgeon.tremor_band_hz[1]=14",
            "FIELD names an item of the list 'surgeon.tremor_band_hz', and a list is set "
            "whole: write all its items (e.g. --set 'surgeon.tremor_band_hz=[8.0, 12.0]')",
        ),
        (
            SINUS,
            "task.wall_bodies.0=wall",
            "FIELD names an item of the list 'task.wall_bodies', and a list is set whole: "
            "write all its items (e.g. --set 'task.wall_bodies=[sinus_passage]')",
        ),
        # A task without the field, and a mapping, are named as such, not as lists.
        (
            SINUS,
            "task.fixtures[0].tolerance_deg=1",
            "FIELD names an item of 'task.fixtures', which is not a list of this scenario",
        ),
        (
            SUTURING_MANUAL,
            "robot.initial_positions[0]=1",
            "'robot.initial_positions' is a mapping, not a list: set one entry (e.g. --set "
            "'robot.initial_positions.",
        ),
    ],
)
def test_a_list_item_setting_says_a_list_is_set_whole_and_how(path, setting, message):
    with pytest.raises(ScenarioError) as e:
        ApplySetting(_Loaded(path), setting)
    assert str(e.value).startswith(f"--set {setting!r}: {message}")


def test_the_set_help_says_a_list_is_set_whole(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())  # as argparse wraps it
    assert "a list is set whole, not an item of it ('task.fixtures=[{...}, ...]')" in help_text


def test_the_cli_applies_settings_and_checks_their_ranges(tmp_path, capsys):
    log = tmp_path / "log.npz"
    argv = ["simulate", "virtual_rcm", "--quiet", "--log", str(log)]
    assert main([*argv, "--set", "duration=0.05", "--set", "plant.mode=kinematic"]) == 0
    (trial,) = LoadLogs(log)
    assert trial.meta["plant_mode"] == "kinematic"
    assert trial.t[-1] == pytest.approx(0.05)
    assert np.all(np.isfinite(trial.q))
    # Ranges are checked after the settings, as a file's are.
    assert main([*argv, "--set", "task.cone_angle_deg=-5"]) == 2
    assert "field 'task.cone_angle_deg': must be a finite number > 0" in capsys.readouterr().err
    assert main(["robot-driver", "virtual_rcm", "--set", "plant.time_step=0"]) == 2
    assert "field 'plant.time_step': must be a finite number > 0" in capsys.readouterr().err


def test_settings_may_fix_fields_checked_together(tmp_path, capsys):
    """The file, the options and the settings are checked once, together: a faster control
    period needs a plant time step no longer than it, and ``--set`` may give that."""
    log = tmp_path / "log.npz"
    argv = ["simulate", "virtual_rcm", "--quiet", "--duration", "0.01", "--control-period"]
    assert main([*argv, "0.0005", "--log", str(log)]) == 2
    assert "(e.g. --set plant.time_step=0.0005)" in capsys.readouterr().err
    assert main([*argv, "0.0005", "--set", "plant.time_step=0.0005", "--log", str(log)]) == 0
    (trial,) = LoadLogs(log)
    assert np.diff(trial.t)[-1] == pytest.approx(0.0005)
