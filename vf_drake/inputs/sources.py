"""One place that wires the chosen input source between the surgeon and the controller.

Every source ends in the same contract: ``user_input`` — the desired spatial velocity of the
task's command frame, [ω; v] in world (rad/s, m/s) — and ``user_input_valid`` (1 = valid).
"""

from pydrake.systems.primitives import ConstantVectorSource

from vf_drake.errors import ScenarioError, format_choices
from vf_drake.inputs.config import INPUT_SOURCES


def AddInputSource(builder, source, scenario, surgeon, plant, task, robot_state, *, meshcat, seed):
    """Adds the input source; returns its (user_input, user_input_valid, relax or None) ports.

    Args:
        source: ``"script"``, ``"force"``, ``"joystick"`` or ``"master"``.
        scenario: The scenario (its ``input`` settings are used).
        surgeon: The :class:`~vf_drake.inputs.surgeon.SimulatedSurgeon` in the builder.
        plant: The controller's plant (kinematics of the sensor and command frames).
        task: The task (its command frame).
        robot_state: The robot's true [q; v] port.
        meshcat: The Meshcat the joystick reads, or None.
        seed: The trial's seed (sensor noise).
    """
    if source not in INPUT_SOURCES:
        raise ScenarioError(
            f"field 'input.source': must be {format_choices(INPUT_SOURCES)}; got {source!r}"
        )
    if source == "script":
        # The surgeon's hand motion goes straight to the controller: an ideal input device.
        valid = builder.AddNamedSystem("input", ConstantVectorSource([1.0]))
        return surgeon.GetOutputPort("twist"), valid.get_output_port(), None
    raise ScenarioError(f"input source '{source}' is not available yet")
