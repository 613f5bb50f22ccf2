"""SimulatedSurgeon and the hands on each device: intent, tremor, drift, aim error, seeding."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix
from scipy import signal

from vf_drake.diagram import MakeControlModel
from vf_drake.inputs.config import SurgeonConfig
from vf_drake.inputs.joystick import apply_dead_zone
from vf_drake.inputs.surgeon import HandOnJoystick, HandOnMaster, SimulatedSurgeon
from vf_drake.tasks import MakeTask, TaskContext

from scenario_tasks import STEADY_HAND_TOOL_TIP, checked_scenario

LINE_TASK = (
    STEADY_HAND_TOOL_TIP
    + """name: line
task: !FixtureListTask
  fixtures:
    - {type: MoveAlongLine, name: line, frame: tool_tip, direction: [1, 0, 0]}
  velocity: [0.004, 0.0, 0.0]
  angular_velocity: [0.0, 0.0, 0.1]
"""
)
QUIET = dict(tremor_amplitude=0.0, tremor_angular_amplitude=0.0, drift_speed=0.0, wobble=0.0)


@pytest.fixture(scope="module")
def setup():
    scenario = checked_scenario(LINE_TASK)
    model = MakeControlModel(scenario)
    task = MakeTask(scenario.task, TaskContext(model.plant, model.q0, model.task_frames, None))
    return model, task


def sample(system, outputs, times, q=None, model=None, inputs=None):
    """Evaluates ``outputs`` of a LeafSystem at the given times (inputs fixed)."""
    context = system.CreateDefaultContext()
    if model is not None:
        n = model.plant.num_positions()
        state = np.r_[model.q0 if q is None else q, np.zeros(n)]
        system.GetInputPort("robot_state").FixValue(context, state)
    for name, value in (inputs or {}).items():
        system.GetInputPort(name).FixValue(context, value)
    rows = {name: [] for name in outputs}
    for t in times:
        context.SetTime(t)
        if context.num_discrete_state_groups():  # a sampled system: take its sample at t
            context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
        for name in outputs:
            rows[name].append(system.GetOutputPort(name).Eval(context).copy())
    return {name: np.array(v) for name, v in rows.items()}


def surgeon(setup, seed=0, **config):
    model, task = setup
    return SimulatedSurgeon(task, model.plant, replace(SurgeonConfig(), **config), seed=seed)


def test_default_tremor_is_50_um_rms_in_the_8_to_12_hz_band(setup):
    """The default hand: 50 µm RMS per axis (Riviere et al. 1997), its power in 8–12 Hz."""
    assert SurgeonConfig().tremor_amplitude == 50e-6
    assert "Riviere" in SurgeonConfig.__doc__
    fs = 1000.0
    t = np.arange(0, 20.0, 1 / fs)
    tremor = sample(surgeon(setup, seed=4), ["tremor"], t, model=setup[0])["tremor"]
    rms = np.sqrt(np.mean(tremor[:, 3:] ** 2, axis=0))
    np.testing.assert_allclose(rms, 50e-6, rtol=0.2)
    f, psd = signal.welch(tremor[:, 3:], fs=fs, nperseg=4000, axis=0)
    inside = (f >= 7.5) & (f <= 12.5)
    assert np.sum(psd[inside]) / np.sum(psd) > 0.95


def test_tremor_rate_is_the_derivative_of_the_tremor(setup):
    s = surgeon(setup, seed=5)
    t = np.arange(0.0, 1.0, 1e-4)
    out = sample(s, ["tremor", "tremor_rate"], t, model=setup[0])
    derivative = np.gradient(out["tremor"], t, axis=0)
    np.testing.assert_allclose(out["tremor_rate"][5:-5], derivative[5:-5], atol=2e-3 * 3e-3)


def test_twist_is_intent_plus_drift_and_tremor(setup):
    """Without aim error and wobble, twist − tremor_rate is the intent plus a slow drift."""
    s = surgeon(setup, seed=6, aim_error=0.0, wobble=0.0)
    t = np.arange(0.0, 10.0, 1e-2)
    out = sample(s, ["twist", "intent", "tremor_rate"], t, model=setup[0])
    np.testing.assert_allclose(out["intent"][0], [0, 0, 0.1, 0.004, 0, 0])
    deliberate = out["twist"] - out["tremor_rate"]
    np.testing.assert_allclose(deliberate[:, :3], out["intent"][:, :3], atol=1e-15)
    drift = deliberate[:, 3:] - out["intent"][:, 3:]
    rms = np.sqrt(np.mean(drift**2, axis=0))
    assert np.all((rms > 0.3 * 2e-4) & (rms < 3 * 2e-4)), rms
    # Slow: its power is below 1 Hz (the drift's band is 0.1–0.5 Hz for a 2 s time constant).
    f, psd = signal.welch(drift, fs=100.0, nperseg=1000, axis=0)
    assert np.sum(psd[f <= 1.0]) / np.sum(psd) > 0.99


def test_aim_error_turns_the_intent_by_a_seeded_angle(setup):
    angles = []
    for seed in range(40):
        s = surgeon(setup, seed=seed, **QUIET)
        out = sample(s, ["twist", "intent"], [0.5], model=setup[0])
        v, intent = out["twist"][0][3:], out["intent"][0][3:]
        np.testing.assert_allclose(np.linalg.norm(v), np.linalg.norm(intent))
        angles.append(np.arccos(np.clip(v @ intent / np.linalg.norm(v) ** 2, -1, 1)))
    angles = np.array(angles)
    assert len(np.unique(np.round(angles, 9))) == 40  # each trial aims differently
    # |N(0, σ)| has mean σ √(2/π); the component about the motion axis does not turn it, so
    # the angle seen is smaller: bounded by the aim error.
    assert 0.2 * 0.05 < np.mean(angles) < 0.05


def test_same_seed_same_hand_other_seed_other_hand(setup):
    t = np.linspace(0, 2, 50)
    a = sample(surgeon(setup, seed=1), ["twist"], t, model=setup[0])["twist"]
    b = sample(surgeon(setup, seed=1), ["twist"], t, model=setup[0])["twist"]
    c = sample(surgeon(setup, seed=2), ["twist"], t, model=setup[0])["twist"]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_hand_on_joystick_pushes_past_the_dead_zone():
    """After the joystick's dead zone, the deflection gives back the deliberate twist."""
    hand = HandOnJoystick(0.01, 1.0, 0.08, 0.02, 0.35)
    twist = np.array([0.3, -0.02, 0.0, 0.004, -0.0005, 0.0])
    out = sample(
        hand,
        ["deflection"],
        [0.0],
        inputs={"twist": twist, "tremor_rate": np.zeros(6), "tremor": np.zeros(6)},
    )["deflection"][0]
    scale = np.r_[[1.0] * 3, [0.01] * 3]
    np.testing.assert_allclose(apply_dead_zone(out, 0.08) * scale, twist, atol=1e-15)


def test_hand_on_joystick_turns_tremor_into_a_small_stick_displacement():
    """A 50 µm tremor on a 20 mm stick is 0.25 % of full scale: inside the dead zone."""
    hand = HandOnJoystick(0.01, 1.0, 0.08, 0.02, 0.35)
    tremor = np.r_[1e-3, 0, 0, 50e-6, 0, 0]
    tremor_rate = np.r_[0.06, 0, 0, 3e-3, 0, 0]
    out = sample(
        hand,
        ["deflection"],
        [0.0],
        inputs={"twist": tremor_rate, "tremor_rate": tremor_rate, "tremor": tremor},
    )["deflection"][0]
    np.testing.assert_allclose(out, [1e-3 / 0.35, 0, 0, 50e-6 / 0.02, 0, 0], atol=1e-15)
    np.testing.assert_array_equal(apply_dead_zone(out, 0.08), 0.0)


def test_hand_on_master_scales_the_deliberate_motion_not_the_tremor():
    R_WB = RotationMatrix(RollPitchYaw(0.0, 0.0, np.pi / 2)).matrix()
    hand = HandOnMaster(scale=0.2, angular_scale=0.5, R_WB=R_WB)
    tremor = np.r_[0.0, 0.0, 0.01, 0.001, 0.0, 0.0]
    deliberate = np.r_[0.1, 0.0, 0.0, 0.0, 0.004, 0.0]
    out = sample(
        hand,
        ["master_twist"],
        [0.0],
        inputs={"twist": deliberate + tremor, "tremor_rate": tremor},
    )["master_twist"][0]
    V_W = np.r_[deliberate[:3] / 0.5, deliberate[3:] / 0.2] + tremor
    np.testing.assert_allclose(out, np.r_[R_WB.T @ V_W[:3], R_WB.T @ V_W[3:]], atol=1e-15)
