"""Joystick: Meshcat gamepad messages (injected as Drake's own tests do), sliders, buttons."""

from dataclasses import replace

import msgpack
import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from vf_drake.errors import ScenarioError
from vf_drake.inputs.config import JoystickConfig
from vf_drake.inputs.joystick import (
    PAUSE_BUTTON,
    RELAX_BUTTON,
    SLIDER_PREFIX,
    Joystick,
    apply_dead_zone,
)

CONFIG = JoystickConfig()
POLL = CONFIG.poll_period


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


class Pad:
    """A joystick in a simulator, and a way to send it browser messages."""

    def __init__(self, meshcat, config=CONFIG):
        self.meshcat = meshcat
        self.joystick = Joystick(config, meshcat)
        self.simulator = Simulator(self.joystick)
        self.context = self.simulator.get_mutable_context()
        self.gamepad(axes=[0.0, 0.0, 0.0, 0.0])
        self.simulator.Initialize()

    def gamepad(self, axes, buttons=(), index=0):
        """The message Meshcat's javascript sends for the browser Gamepad API."""
        message = {
            "type": "gamepad",
            "name": "",
            "gamepad": {"index": index, "button_values": list(buttons), "axes": list(axes)},
        }
        self.meshcat._InjectWebsocketMessage(msgpack.packb(message))

    def click(self, name):
        self.meshcat._InjectWebsocketMessage(msgpack.packb({"type": "button", "name": name}))

    def poll(self):
        """Advances one poll period and returns (user_input, valid, relax)."""
        self.simulator.AdvanceTo(self.context.get_time() + POLL)
        j, c = self.joystick, self.context
        return (
            j.GetOutputPort("user_input").Eval(c),
            j.GetOutputPort("user_input_valid").Eval(c)[0],
            j.GetOutputPort("relax").Eval(c)[0],
        )


def buttons(pressed=()):
    values = [0.0] * 17  # the standard mapping's 17 buttons
    for b in pressed:
        values[b] = 1.0
    return values


def test_dead_zone_then_rescaled_to_full_scale():
    d = apply_dead_zone([0.05, -0.08, 0.54, -1.0, 2.0, np.nan], 0.08)
    np.testing.assert_allclose(d, [0.0, 0.0, 0.5, -1.0, 1.0, 0.0])


def test_sticks_command_the_world_velocity(meshcat):
    """Left stick x → +x, left stick up (−1) → +y, right stick up → +z; dead zone applied."""
    pad = Pad(meshcat)
    pad.gamepad(axes=[0.54, -1.0, 0.7, 0.05], buttons=buttons())
    user, valid, relax = pad.poll()
    d = CONFIG.dead_zone
    expected_v = CONFIG.max_speed * np.array([(0.54 - d) / (1 - d), 1.0, 0.0])
    np.testing.assert_allclose(user, np.r_[0, 0, 0, expected_v])
    assert valid == 1.0 and relax == 0.0


def test_rotate_button_turns_the_sticks_into_angular_velocity(meshcat):
    pad = Pad(meshcat)
    pad.gamepad(axes=[0.0, 0.0, 0.0, -1.0], buttons=buttons([CONFIG.rotate_button]))
    user, valid, _ = pad.poll()
    np.testing.assert_allclose(user, [0, 0, CONFIG.max_angular_speed, 0, 0, 0])
    assert valid == 1.0


def test_pause_button_toggles_on_each_press(meshcat):
    pad = Pad(meshcat)
    axes = [1.0, 0.0, 0.0, 0.0]
    pad.gamepad(axes, buttons([CONFIG.pause_button]))
    user, valid, _ = pad.poll()
    assert valid == 0.0
    np.testing.assert_array_equal(user, 0.0)  # paused: nothing commanded
    pad.gamepad(axes, buttons())  # released: still paused
    assert pad.poll()[1] == 0.0
    pad.gamepad(axes, buttons([CONFIG.pause_button]))  # pressed again: resumes
    user, valid, _ = pad.poll()
    assert valid == 1.0
    np.testing.assert_allclose(user[3], CONFIG.max_speed)
    pad.gamepad(axes, buttons([CONFIG.pause_button]))  # held: no new toggle
    assert pad.poll()[1] == 1.0


def test_relax_button_is_held(meshcat):
    pad = Pad(meshcat)
    pad.gamepad([0, 0, 0, 0], buttons([CONFIG.relax_button]))
    assert pad.poll()[2] == 1.0
    pad.gamepad([0, 0, 0, 0], buttons())
    assert pad.poll()[2] == 0.0


def test_a_gamepad_that_stops_reporting_axes_is_lost(meshcat):
    pad = Pad(meshcat)
    pad.gamepad([1.0, 0, 0, 0], buttons())
    assert pad.poll()[1] == 1.0
    pad.gamepad([], [])
    user, valid, _ = pad.poll()
    assert valid == 0.0
    np.testing.assert_array_equal(user, 0.0)
    pad.gamepad([0.5, 0, 0, 0], buttons())  # plugged back in
    assert pad.poll()[1] == 1.0


def test_sliders_and_meshcat_buttons_without_a_gamepad():
    meshcat = Meshcat()  # no gamepad message has ever arrived here
    joystick = Joystick(CONFIG, meshcat)
    simulator = Simulator(joystick)
    simulator.Initialize()
    context = simulator.get_mutable_context()
    meshcat.SetSliderValue(SLIDER_PREFIX + "vz", -0.54)
    meshcat.SetSliderValue(SLIDER_PREFIX + "wx", 1.0)
    simulator.AdvanceTo(POLL)
    user = joystick.GetOutputPort("user_input").Eval(context)
    np.testing.assert_allclose(
        user, [CONFIG.max_angular_speed, 0, 0, 0, 0, -0.5 * CONFIG.max_speed]
    )

    meshcat._InjectWebsocketMessage(msgpack.packb({"type": "button", "name": PAUSE_BUTTON}))
    simulator.AdvanceTo(2 * POLL)
    assert joystick.GetOutputPort("user_input_valid").Eval(context)[0] == 0.0
    meshcat._InjectWebsocketMessage(msgpack.packb({"type": "button", "name": RELAX_BUTTON}))
    meshcat._InjectWebsocketMessage(msgpack.packb({"type": "button", "name": PAUSE_BUTTON}))
    simulator.AdvanceTo(3 * POLL)
    assert joystick.GetOutputPort("user_input_valid").Eval(context)[0] == 1.0
    assert joystick.GetOutputPort("relax").Eval(context)[0] == 1.0  # the relax button toggles


def test_deflection_port_replaces_the_sticks(meshcat):
    joystick = Joystick(CONFIG, meshcat)
    context = joystick.CreateDefaultContext()
    joystick.GetInputPort("deflection").FixValue(context, [0, 0, -1.0, 0.54, 0, 0])
    Pad(meshcat).gamepad([1.0, 1.0, 1.0, 1.0], buttons())  # ignored for the axes
    simulator = Simulator(joystick, context)
    simulator.AdvanceTo(POLL)
    user = joystick.GetOutputPort("user_input").Eval(context)
    np.testing.assert_allclose(
        user, [0, 0, -CONFIG.max_angular_speed, 0.5 * CONFIG.max_speed, 0, 0]
    )


def test_updates_once_per_poll_period(meshcat):
    pad = Pad(meshcat, replace(CONFIG, poll_period=0.05))
    pad.simulator.AdvanceTo(0.01)  # polled at t = 0
    pad.gamepad([1.0, 0, 0, 0], buttons())
    pad.simulator.AdvanceTo(0.04)  # not polled again yet
    np.testing.assert_array_equal(pad.joystick.GetOutputPort("user_input").Eval(pad.context), 0.0)
    pad.simulator.AdvanceTo(0.0501)  # the update at 0.05 runs as the step leaves 0.05
    assert pad.joystick.GetOutputPort("user_input").Eval(pad.context)[3] == CONFIG.max_speed


def test_bad_poll_period_is_a_clear_error():
    with pytest.raises(ScenarioError) as e:
        Joystick(replace(CONFIG, poll_period=0.0))
    assert str(e.value) == "field 'input.joystick.poll_period': must be finite and > 0 s; got 0.0"
