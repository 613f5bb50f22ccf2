"""The tremor-attenuation figure, and ≥ 20 dB with the force sensor and fixtures on."""

import math

import numpy as np
import pytest

from vf_drake.kinematics import FrameKinematics, TaskFrame
from vf_drake.logs import ARRAYS, TrialLog
from vf_drake.safety import Status
from vf_drake.simulation import RunScenario
from vf_drake.tremor import TremorAttenuation, accumulated_rotation, band_power, trial_attenuation

from scenario_tasks import STEADY_HAND_TOOL_TIP, checked_scenario

FS = 1000.0

# Push along a line (VF3) with the tool held vertical (VF2): one free direction, the line's.
LINE_TASK = (
    STEADY_HAND_TOOL_TIP
    + """name: line_with_fixtures
task: !FixtureListTask
  fixtures:
    - {type: MoveAlongLine, name: line, frame: tool_tip, direction: [1, 0, 0], tolerance: 1.0e-4}
    - {type: MaintainDirection, name: axis, frame: tool_tip, tolerance_deg: 0.5}
  velocity: [0.004, 0.0, 0.0]
  reverse_period: 2.0
duration: 3.0
trials: 3
"""
)


def line_scenario():
    scenario = checked_scenario(LINE_TASK)
    return scenario


def test_band_power_of_a_sinusoid():
    t = np.arange(0, 10.0, 1 / FS)
    x = 2e-5 * np.sin(2 * math.pi * 10.0 * t)
    assert band_power(x, FS) == pytest.approx(0.5 * 2e-5**2, rel=0.05)
    slow = 1e-3 * np.sin(2 * math.pi * 1.0 * t) + 1e-3 * t  # motion and a ramp: outside
    assert band_power(slow, FS) < 1e-5 * band_power(x, FS)  # 50 times the tremor: < -50 dB
    both = np.column_stack([x, 2 * x])
    assert band_power(both, FS) == pytest.approx(5 * band_power(x, FS), rel=1e-9)


def test_accumulated_rotation_integrates_the_angular_velocity():
    from pydrake.math import RotationMatrix

    t = np.arange(0, 1.0, 1 / FS)
    theta = 1e-3 * np.sin(2 * math.pi * 9.0 * t)
    R = [RotationMatrix.MakeXRotation(a).matrix() for a in theta]
    np.testing.assert_allclose(accumulated_rotation(R)[:, 0], theta - theta[0], atol=1e-12)


class FakeKinematics:
    """kinematics(frame, q): the 'robot' whose tip position is q[:3] and rotation about x q[3]."""

    def __call__(self, frame, q):
        from pydrake.math import RotationMatrix

        R = RotationMatrix.MakeXRotation(q[3]).matrix()
        return FrameKinematics(q[:3].copy(), R, R[:, 2], np.zeros((6, 4)))


def synthetic_log(gain: float, seconds: float = 4.0):
    """A log whose tool moves at 5 mm/s plus ``gain`` times the surgeon's 10 Hz tremor."""
    t = np.arange(0, seconds, 1 / FS)
    rng = np.random.default_rng(0)
    phase = rng.uniform(0, 2 * math.pi, 4)
    tremor = np.zeros((len(t), 6))
    for axis in range(3):
        tremor[:, 3 + axis] = 50e-6 * math.sqrt(2) * np.sin(2 * math.pi * 10 * t + phase[axis])
    tremor[:, 0] = 1e-3 * math.sqrt(2) * np.sin(2 * math.pi * 9 * t + phase[3])
    q = np.zeros((len(t), 4))
    q[:, 0] = 0.005 * t
    q[:, :3] += gain * tremor[:, 3:]
    q[:, 3] = 0.3 * t + gain * tremor[:, 0]
    zeros = np.zeros((len(t), 6))
    values = dict.fromkeys(ARRAYS)
    values.update(t=t, q=q, v=q, q_cmd=q, tremor=tremor, twist=zeros, intent=zeros)
    values.update(user_input=zeros, status=np.zeros((len(t), 4)), input_valid=np.ones(len(t)))
    values.update(phase=np.zeros(len(t)), fixture_errors=zeros, goal_errors=zeros)
    return TrialLog(**values, meta={})


def test_attenuation_of_a_known_gain():
    """Motion = 0.1 × tremor (+ slow motion) → 20 dB, in translation and in rotation."""
    frame = TaskFrame("tip", "tip")
    result = trial_attenuation(synthetic_log(0.1), frame, FakeKinematics())
    assert result["translation"] == pytest.approx(20.0, abs=0.2)
    assert result["rotation"] == pytest.approx(20.0, abs=0.2)
    passthrough = trial_attenuation(synthetic_log(1.0), frame, FakeKinematics())
    assert passthrough["translation"] == pytest.approx(0.0, abs=0.2)


def test_metrics_entries_over_trials():
    frame = TaskFrame("tip", "tip")
    logs = [synthetic_log(0.1), synthetic_log(0.01)]
    figure = TremorAttenuation(logs, frame, FakeKinematics())
    entry = figure["tremor_attenuation_db"]
    assert entry["mean"] == pytest.approx(30.0, abs=0.3)
    assert entry["min"] == pytest.approx(20.0, abs=0.2)
    assert entry["std"] == pytest.approx(10.0, abs=0.2)
    assert (entry["unit"], entry["band_hz"], entry["frame"]) == ("dB", [8.0, 12.0], "tip")
    assert figure["tremor_attenuation_angular_db"]["mean"] == pytest.approx(30.0, abs=0.3)


def test_no_tremor_or_too_short_gives_no_figure():
    frame = TaskFrame("tip", "tip")
    quiet = synthetic_log(0.1)
    quiet.tremor[:] = 0.0
    assert TremorAttenuation([quiet], frame, FakeKinematics()) == {
        "tremor_attenuation_db": None,
        "tremor_attenuation_angular_db": None,
    }
    short = synthetic_log(0.1, seconds=0.3)
    assert _figures(trial_attenuation(short, frame, FakeKinematics())) == (None, None)
    # One row per 50 ms control tick cannot resolve 12 Hz.
    coarse = synthetic_log(0.1).truncated(4000)
    for name in ARRAYS:
        setattr(coarse, name, getattr(coarse, name)[::50])
    assert _figures(trial_attenuation(coarse, frame, FakeKinematics())) == (None, None)


def _figures(result) -> tuple:
    return result["translation"], result["rotation"]


def test_a_held_run_gives_no_figure_and_a_pinned_tool_a_lower_bound():
    """Held, the robot passes no tremor because it does not move (a held run had read 251 dB);
    pinned by a fixture, the motion left is rounding, and the figure only a bound."""
    frame = TaskFrame("tip", "tip")
    held = synthetic_log(0.0)
    held.status[:, 0] = float(Status.INPUT_OUT_OF_RANGE)
    held.status[: len(held.t) // 3, 0] = float(Status.OK)  # moving on a third of the ticks
    assert _figures(trial_attenuation(held, frame, FakeKinematics())) == (None, None)
    pinned = synthetic_log(0.1)
    pinned.q[:, :3] = 0.1 + 1e-6 * pinned.tremor[:, 3:]  # the tip held: 50 pm of 50 µm
    result = trial_attenuation(pinned, frame, FakeKinematics())
    assert result["lower_bound"] == {"translation": True, "rotation": False}
    # The 1 nm floor against 50 µm RMS on each of three axes: 10 log10(3 (5e-5)² / 1e-18).
    assert result["translation"] == pytest.approx(98.75, abs=0.2)
    figure = TremorAttenuation([pinned, synthetic_log(0.1)], frame, FakeKinematics())
    assert figure["tremor_attenuation_db"]["lower_bound"]
    assert figure["tremor_attenuation_db"]["min"] == pytest.approx(20.0, abs=0.2)
    assert not figure["tremor_attenuation_angular_db"]["lower_bound"]


def test_force_sensor_with_fixtures_attenuates_tremor_by_20_db():
    """The issue's target: with VF2 + VF3 on and the force sensor, ≥ 20 dB in every trial.

    The same surgeon through the ideal scripted device passes most of the tremor along the
    line (the one free direction), which shows the figure is the filter's doing, not the
    fixtures' alone.
    """
    force = RunScenario(line_scenario(), input_source="force", progress=False).metrics
    figure = force["tremor_attenuation_db"]
    assert figure["min"] >= 20.0, figure
    assert force["tremor_attenuation_angular_db"]["min"] >= 20.0
    assert force["errors"]["fixture.line"]["max"] < 0.1  # mm: the fixtures still hold
    script = RunScenario(line_scenario(), input_source="script", trials=1, progress=False)
    assert script.metrics["tremor_attenuation_db"]["mean"] < 10.0
