"""Joystick: a rate input — stick deflection is the desired velocity of the command frame.

The axes come, in order of precedence, from the ``deflection`` input port (simulation: the
surgeon's hand on six simulated axes), from the gamepad in the Meshcat browser window
(:meth:`pydrake.geometry.Meshcat.GetGamepad`, the browser Gamepad API), or from six Meshcat
sliders when no gamepad has been seen. The buttons always come from Meshcat: a gamepad button
(or the "Pause / resume" Meshcat button) toggles the pause; a held gamepad button (or the
"Relax constraints" Meshcat button, which toggles) is the user's explicit request of §22.2.2
to relax the constraints.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vf_drake.checks import finite_positive
from vf_drake.errors import ScenarioError
from vf_drake.geometry import twist
from vf_drake.inputs.config import JoystickConfig
from vf_drake.inputs.meshcat_buttons import PAUSE_BUTTON, RELAX_BUTTON, Toggled

#: The six simulated or slider axes, in the order of the ``deflection`` port.
AXIS_NAMES = ("wx", "wy", "wz", "vx", "vy", "vz")
#: The Meshcat controls of the slider fallback.
SLIDER_PREFIX = "joystick "

# Discrete state layout.
_DEFLECTION = slice(0, 6)
(
    _PAUSED,
    _RELAX_TOGGLED,
    _RELAX,
    _PAUSE_HELD,
    _PAUSE_CLICKS,
    _RELAX_CLICKS,
    _GAMEPAD_SEEN,
    _HAD_CONNECTION,
    _LOST,
) = range(6, 15)
_STATE_SIZE = 15


def apply_dead_zone(deflection: np.ndarray, dead_zone: float) -> np.ndarray:
    """Per axis: 0 inside ±dead_zone, then rescaled so ±1 stays ±1; clipped to [−1, 1].

    Non-finite deflections become 0.
    """
    d = np.clip(np.nan_to_num(np.asarray(deflection, dtype=float), nan=0.0), -1.0, 1.0)
    magnitude = np.maximum(np.abs(d) - dead_zone, 0.0) / (1.0 - dead_zone)
    return np.sign(d) * magnitude


class Joystick(LeafSystem):
    """A gamepad (or sliders, or simulated axes) mapped to the controller's user input.

    .. pydrake_system::

        name: Joystick
        input_ports:
        - deflection (optional)
        output_ports:
        - user_input
        - user_input_valid
        - relax
        - deflection

    Input ports:
        deflection: Simulated stick deflections [ωx, ωy, ωz, vx, vy, vz] in [−1, 1] (world
            axes), size 6. When connected it replaces the gamepad and the sliders.

    Output ports (from state, updated every ``poll_period``):
        user_input: The desired spatial velocity of the task's command frame, [ω; v] in world
            (rad/s, m/s), size 6: ``max_angular_speed`` and ``max_speed`` times the deflection
            after the dead zone.
        user_input_valid: 1 valid; 0 while paused, or while the gamepad is lost (it was seen
            and has disappeared or reports no axes, or every browser that was connected has
            disconnected); size 1. With the ``deflection`` port connected only the pause
            counts.
        relax: 1 while the user asks to relax the constraints, else 0; size 1.
        deflection: The deflections after the dead zone, size 6.

    Args:
        config: A :class:`~vf_drake.inputs.config.JoystickConfig`.
        meshcat: The Meshcat to read (gamepad, sliders, buttons), or None (then only the
            ``deflection`` port drives it and it cannot pause).
    """

    def __init__(self, config: JoystickConfig, meshcat=None):
        super().__init__()
        finite_positive(
            config.poll_period, "field 'input.joystick.poll_period':", "s", error=ScenarioError
        )
        self.config = config
        self._meshcat = meshcat
        self._scale = np.r_[[config.max_angular_speed] * 3, [config.max_speed] * 3]
        if meshcat is not None:
            _AddControls(meshcat)
        self._deflection_port = self.DeclareVectorInputPort("deflection", 6)
        self._state = self.DeclareDiscreteState(_STATE_SIZE)
        self.DeclareVectorOutputPort("user_input", 6, self._CalcUserInput, {self.xd_ticket()})
        self.DeclareVectorOutputPort("user_input_valid", 1, self._CalcValid, {self.xd_ticket()})
        self.DeclareVectorOutputPort("relax", 1, self._CalcRelax, {self.xd_ticket()})
        self.DeclareVectorOutputPort("deflection", 6, self._CalcDeflection, {self.xd_ticket()})
        self.DeclareInitializationDiscreteUpdateEvent(self._Initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(config.poll_period, 0.0, self._Poll)

    # ------------------------------------------------------------------ events

    def _Initialize(self, context, discrete_state):
        """Starts unpaused and unrelaxed, counting Meshcat clicks from now on."""
        x = np.zeros(_STATE_SIZE)
        if self._meshcat is not None:
            x[_PAUSE_CLICKS] = self._meshcat.GetButtonClicks(PAUSE_BUTTON)
            x[_RELAX_CLICKS] = self._meshcat.GetButtonClicks(RELAX_BUTTON)
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)
        self._Poll(context, discrete_state)

    def _Poll(self, context, discrete_state):
        c = self.config
        x = discrete_state.get_vector(self._state).value().copy()
        meshcat = self._meshcat
        gamepad = meshcat.GetGamepad() if meshcat is not None else None
        # A gamepad that reports no axes any more (unplugged) counts as gone.
        connected = gamepad is not None and gamepad.index is not None and len(gamepad.axes) > 0
        pause_held = relax_held = False
        axes = np.zeros(6)
        if connected:
            x[_GAMEPAD_SEEN] = 1.0
            buttons = list(gamepad.button_values)
            pause_held = _pressed(buttons, c.pause_button)
            relax_held = _pressed(buttons, c.relax_button)
            axes = self._GamepadAxes(gamepad)
        elif meshcat is not None:
            axes = np.array([meshcat.GetSliderValue(SLIDER_PREFIX + a) for a in AXIS_NAMES])
        lost = False
        if self._deflection_port.HasValue(context):
            axes = self._deflection_port.Eval(context)
        elif meshcat is not None:
            # Nobody can move the stick: the gamepad vanished, or every browser has gone.
            active = meshcat.GetNumActiveConnections() > 0
            x[_HAD_CONNECTION] = 1.0 if (active or x[_HAD_CONNECTION] > 0.5) else 0.0
            lost = (x[_GAMEPAD_SEEN] > 0.5 and not connected) or (
                x[_HAD_CONNECTION] > 0.5 and not active
            )

        # The pause toggles on a rising edge of its gamepad button or a Meshcat click.
        if pause_held and x[_PAUSE_HELD] < 0.5:
            x[_PAUSED] = 1.0 - x[_PAUSED]
        x[_PAUSE_HELD] = 1.0 if pause_held else 0.0
        if meshcat is not None:
            for button, toggled, counted in (
                (PAUSE_BUTTON, _PAUSED, _PAUSE_CLICKS),
                (RELAX_BUTTON, _RELAX_TOGGLED, _RELAX_CLICKS),
            ):
                clicks = meshcat.GetButtonClicks(button)
                x[toggled] = float(Toggled(x[toggled] > 0.5, clicks, int(x[counted])))
                x[counted] = clicks
        x[_RELAX] = 1.0 if (relax_held or x[_RELAX_TOGGLED] > 0.5) else 0.0
        x[_LOST] = 1.0 if lost else 0.0
        x[_DEFLECTION] = apply_dead_zone(axes, c.dead_zone)
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _GamepadAxes(self, gamepad) -> np.ndarray:
        """The six deflections [ω; v] from the gamepad's sticks and the rotate button."""
        c = self.config
        values = list(gamepad.axes)
        sticks = np.array(
            [
                sign * values[index] if index < len(values) else 0.0
                for index, sign in zip(c.axes, c.axis_signs)
            ]
        )
        if _pressed(list(gamepad.button_values), c.rotate_button):
            return twist(sticks, 0.0)
        return twist(0.0, sticks)

    # ----------------------------------------------------------------- outputs

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).value()

    def _valid(self, x) -> bool:
        return x[_PAUSED] < 0.5 and x[_LOST] < 0.5

    def _CalcUserInput(self, context, output: BasicVector):
        x = self._x(context)
        output.SetFromVector(self._scale * x[_DEFLECTION] if self._valid(x) else np.zeros(6))

    def _CalcValid(self, context, output: BasicVector):
        output.SetFromVector([1.0 if self._valid(self._x(context)) else 0.0])

    def _CalcRelax(self, context, output: BasicVector):
        output.SetFromVector([self._x(context)[_RELAX]])

    def _CalcDeflection(self, context, output: BasicVector):
        output.SetFromVector(self._x(context)[_DEFLECTION])


def _pressed(buttons: list, index: int) -> bool:
    return index < len(buttons) and buttons[index] >= 0.5


def _AddControls(meshcat) -> None:
    """Adds the slider fallback (reusing existing sliders) and the two buttons to Meshcat."""
    sliders = set(meshcat.GetSliderNames())
    for name in AXIS_NAMES:
        if SLIDER_PREFIX + name not in sliders:
            meshcat.AddSlider(SLIDER_PREFIX + name, -1.0, 1.0, 0.01, 0.0)
    for name in (PAUSE_BUTTON, RELAX_BUTTON):
        meshcat.AddButton(name)
