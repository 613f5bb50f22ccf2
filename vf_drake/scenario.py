"""Typed scenarios: what a simulated run is, loaded from YAML with Drake's typed loader.

A scenario names the robot (any model file: a ``package://`` URL or a path), its base pose and
initial joint positions, the tool, the phantoms, the task frames, the task (a list of fixtures,
or one of the applications), the input source, the control period, the plant mode, the noise,
the duration and the seed. Every value is SI (m, rad, s) unless its key names another unit
(``..._deg``).

:func:`LoadScenario` reads a file with :func:`pydrake.common.yaml.yaml_load_typed` (a safe
loader: no code runs from YAML) and checks every value; a bad file raises
:class:`~vf_drake.errors.ScenarioError` naming the file, the field and the valid choices.
"""

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.common.schema import Transform

from vf_drake.checks import (
    MAX_PERIOD,
    MIN_PERIOD,
    choice,
    integer,
    non_negative,
    pose,
    positive,
    vector,
)
from vf_drake.clearance.config import KeepClearConfig
from vf_drake.errors import ScenarioError, format_choices
from vf_drake.inputs.config import InputConfig, SurgeonConfig
from vf_drake.lcm_bus import lcm_url
from vf_drake.pacing import PACINGS
from vf_drake.safety import SafetyLimits
from vf_drake.tasks import TaskConfig, task_config_names
from vf_drake.tasks.fixture_list import FixtureListTask

_log = logging.getLogger("vf_drake")

PLANT_MODES = ("kinematic", "dynamic", "lcm")

#: The most trials one run may have.
MAX_TRIALS = 1000

#: Largest scenario file read (bytes): a scenario is a few kB; a bigger file is refused unread.
MAX_SCENARIO_BYTES = 1 << 20


@dataclass
class RobotConfig:
    """The robot: its model file, where it stands and how it starts.

    Attributes:
        model: A ``package://`` URL or a file path (absolute, or relative to the scenario).
        base_frame: The model's frame welded to the world at ``base_pose``.
        base_pose: X_WBase.
        initial_positions: Joint name → initial position (rad or m); others start at 0.
        flange_frame: The frame the tool is welded to.
        rate_scale: Factor on the joint velocity limits (the rate limits of eq. 22.6), in
            (0, 1]: it may only tighten them.
        rate_limits: Joint name → q̇_max (rad/s or m/s), in place of the model's own velocity
            limit (for a model without them) or below it, never above (refused on build);
            ``rate_scale`` applies to these too.
        regularization: The W_q weight of every joint (§22.2.2; 1e-3 … 1e-9 in the paper).
    """

    model: str = "package://vf_drake/steady_hand/steady_hand.sdf"
    base_frame: str = "base"
    base_pose: Transform = field(default_factory=Transform)
    initial_positions: dict[str, float] = field(default_factory=dict)
    flange_frame: str = "tool_flange"
    rate_scale: float = 1.0
    rate_limits: dict[str, float] = field(default_factory=dict)
    regularization: float = 1e-4


@dataclass
class ToolConfig:
    """The tool welded to the robot's flange; an empty ``model`` means no tool.

    Attributes:
        model: A ``package://`` URL or a file path.
        body: The tool's body (or frame) welded to the flange with the identity pose.
    """

    model: str = "package://vf_drake/tools/straight_tool.sdf"
    body: str = "tool"


@dataclass
class PhantomConfig:
    """A phantom (or any fixed object) welded to the world.

    Attributes:
        model: A ``package://`` URL or a file path.
        body: The body welded to the world; empty means the model's first body.
        pose: X_WBody.
    """

    model: str = ""
    body: str = ""
    pose: Transform = field(default_factory=Transform)


@dataclass
class TaskFrameConfig:
    """A task frame: a frame of the robot or tool, with an offset and an axis.

    Attributes:
        name: Its name, used by fixtures and metrics.
        frame: A body or frame of the robot or tool, e.g. ``tool_tip``.
        offset: X_PF, the task frame's pose in that frame.
        axis: l̂ in the task frame (normalised), e.g. the tool axis [0, 0, 1].
    """

    name: str = ""
    frame: str = ""
    offset: Transform = field(default_factory=Transform)
    axis: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])


@dataclass
class PdGains:
    """Joint PD gains of the dynamic plant's servo, per joint type (SI: N/m, N·s/m, N·m/rad)."""

    prismatic_kp: float = 2.0e5
    prismatic_kd: float = 2.0e3
    revolute_kp: float = 2.0e3
    revolute_kd: float = 40.0

    def of(self, joint) -> tuple[str, float, float]:
        """(the gains' joint type, k_p, k_d) for a plant joint: ``prismatic`` for a prismatic
        one, ``revolute`` for any other (the servo and its damping check read them so)."""
        kind = "prismatic" if joint.type_name() == "prismatic" else "revolute"
        return kind, getattr(self, f"{kind}_kp"), getattr(self, f"{kind}_kd")


@dataclass
class PlantConfig:
    """How the robot moves.

    Attributes:
        mode: ``"kinematic"`` (the robot follows the command exactly), ``"dynamic"`` (a
            discrete MultibodyPlant with joint PD tracking, and a feedforward that cancels
            gravity and the joints' damping) or ``"lcm"`` (a real robot, over LCM:
            :mod:`vf_drake.robot_lcm`; the run is paced at real time).
        time_step: The dynamic plant's time step (s).
        gravity_compensation: Feed the gravity torques forward (dynamic mode).
        pd: The PD gains (dynamic mode).
        self_contact: Simulate contact among the robot's and the tool's own links (dynamic
            mode; the phantoms never take contact: the fixtures keep the tool clear). Off by
            default: no shipped scenario's links come near each other, and their collision
            geometry would cost SceneGraph up to 18 µs of each 83–102 µs step.
        lcm_url: The LCM URL (lcm mode); empty for Drake's default (UDP multicast).
        state_channel, command_channel: The robot's channels (lcm mode).
        state_timeout: A state older than this is stale (s, lcm mode); 0 for three control
            periods.
        first_state_timeout: How long to wait for the robot's first state (s of wall time,
            lcm mode).
        step_from: Where each tick's step starts: ``"measured"`` (the measured q) or
            ``"command"`` (where the last command sent the robot, at most ``resync_steps``
            from the reading: for a robot whose state arrives ticks late); empty for
            ``"command"`` in lcm mode and ``"measured"`` otherwise. See
            :class:`~vf_drake.controller.VirtualFixtureController`.
        resync_steps: With ``step_from: command``, how far (in rate-limited steps of each
            joint) a step may start from the reading: the most the command runs ahead.
        pacing: How the run keeps real time (lcm mode): ``"spin"`` busy-waits for each tick
            (:class:`~vf_drake.pacing.SpinPacer`: fewer late ticks, one core kept busy) and
            ``"sleep"`` sleeps between them (Drake's ``set_target_realtime_rate``).
    """

    mode: str = "kinematic"
    time_step: float = 1e-3
    gravity_compensation: bool = True
    pd: PdGains = field(default_factory=PdGains)
    self_contact: bool = False
    lcm_url: str = ""
    state_channel: str = "VF_ROBOT_STATE"
    command_channel: str = "VF_ROBOT_COMMAND"
    state_timeout: float = 0.0
    first_state_timeout: float = 5.0
    step_from: str = ""
    resync_steps: float = 3.0
    pacing: str = "spin"

    def step_start(self) -> str:
        """``step_from``, its default resolved by the mode."""
        return self.step_from or ("command" if self.mode == "lcm" else "measured")


@dataclass
class NoiseConfig:
    """Measurement noise, standard deviations (SI), sampled each control period.

    Attributes:
        encoder: Joint position noise (rad or m) on the state the controller reads.
    """

    encoder: float = 0.0


@dataclass
class Scenario:
    """A simulated run. See the module docstring; every field has a default.

    Attributes:
        name: Short name (defaults to the file's stem).
        description: One line for ``vf-drake list``.
        robot, tool, phantoms, task_frames: The scene.
        task: The fixtures (``!FixtureListTask``) or an application task.
        keep_clear: Robot geometry kept clear of the environment in every phase of the task
            (:mod:`vf_drake.clearance.config`), e.g. the tool ≥ 2 mm from a table.
        surgeon: The simulated surgeon's intent, tremor, drift and aim error.
        input: How the surgeon's motion reaches the controller: force sensor, joystick,
            master robot or script.
        control_period: h (s).
        plant: Kinematic or dynamic, and the servo.
        noise: Measurement noise.
        safety: Thresholds of the hold checks.
        solver: The Drake solver, by name.
        duration: Simulated time of one trial (s).
        seed: Random seed of the first trial; trial k uses seed + k.
        trials: Number of trials.
    """

    name: str = ""
    description: str = ""
    robot: RobotConfig = field(default_factory=RobotConfig)
    tool: ToolConfig = field(default_factory=ToolConfig)
    phantoms: dict[str, PhantomConfig] = field(default_factory=dict)
    task_frames: list[TaskFrameConfig] = field(default_factory=list)
    task: TaskConfig = field(default_factory=FixtureListTask)
    keep_clear: list[KeepClearConfig] = field(default_factory=list)
    surgeon: SurgeonConfig = field(default_factory=SurgeonConfig)
    input: InputConfig = field(default_factory=InputConfig)
    control_period: float = 1e-3
    plant: PlantConfig = field(default_factory=PlantConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    safety: SafetyLimits = field(default_factory=SafetyLimits)
    solver: str = "clarabel"
    duration: float = 10.0
    seed: int = 0
    trials: int = 1


def ScenarioFolder(scenario) -> Path:
    """The folder relative model paths resolve in: the scenario file's, or the working one."""
    source = getattr(scenario, "source_path", "")
    return Path(source).parent if source else Path.cwd()


def LoadScenario(path, *, settings=(), **overrides) -> Scenario:
    """Loads and checks a scenario file.

    Args:
        path: The YAML file.
        settings: ``FIELD=VALUE`` strings (the CLI's ``--set``), applied after the overrides;
            the result is checked once, so that settings may change fields checked together
            (e.g. ``plant.time_step`` with the control period).
        **overrides: Top-level fields to replace after loading (e.g. ``duration=1.0``).

    Raises:
        ScenarioError: The file is missing, is not valid YAML, does not match the schema, or
            holds a value out of range; the message names the file and the field.
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    size = path.stat().st_size
    if size > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"{path}: is {size / 2**20:.3g} MiB; a scenario file may be at most "
            f"{MAX_SCENARIO_BYTES // 2**20} MiB"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{path}: cannot be read ({e})") from None
    scenario = LoadScenarioText(text, origin=str(path))
    # Not a schema field, so YAML cannot set it: where relative model paths resolve.
    scenario.source_path = str(path.resolve())
    if not scenario.name:
        scenario.name = path.stem
    for key, value in overrides.items():
        if value is not None:
            setattr(scenario, key, value)
    if settings:
        from vf_drake.scenario_settings import ApplySetting

        for setting in settings:
            scenario = ApplySetting(scenario, setting)
    CheckScenario(scenario, origin=str(path))
    WarnOfUnreadFields(scenario, origin=str(path))
    return scenario


def WarnOfUnreadFields(scenario: Scenario, *, origin: str = "<scenario>") -> None:
    """Logs a warning (the ``vf_drake`` logger) for each field set away from its default that
    the scenario's plant mode does not read: ``plant.pacing``, which only lcm mode reads."""
    pacing = scenario.plant.pacing
    if scenario.plant.mode != "lcm" and pacing != PlantConfig.pacing:
        _log.warning(
            "%s: field 'plant.pacing': %r applies only to plant.mode: lcm; this plant is %r, "
            "which ignores it",
            origin,
            pacing,
            scenario.plant.mode,
        )


def LoadScenarioText(text: str, *, origin: str = "<string>") -> Scenario:
    """Parses scenario YAML text (no checks beyond the schema); see :func:`LoadScenario`."""
    from vf_drake.yaml_errors import load_typed

    return load_typed(text, Scenario, where=origin)


def check_trials(fail, trials, seed) -> None:
    """The number of trials (an integer from 1 to :data:`MAX_TRIALS`) and the first trial's
    seed (an integer ≥ 0 whose last trial's, seed + trials − 1, fits Drake's 32-bit
    ``RandomGenerator``, which would silently wrap it); ``fail(field, message)`` on a bad one."""
    integer(fail, "trials", trials, 1, MAX_TRIALS)
    integer(fail, "seed", seed, 0, 2**32 - trials)


def CheckScenario(scenario: Scenario, *, origin: str = "<scenario>") -> None:
    """Checks values the schema cannot (ranges, choices, references); raises ScenarioError."""

    def fail(field_name, message):
        raise ScenarioError(f"{origin}: field '{field_name}': {message}")

    positive(fail, "control_period", scenario.control_period, upper=MAX_PERIOD, least=MIN_PERIOD)
    positive(fail, "duration", scenario.duration, upper=24 * 3600.0)
    # The plant may step finer than the controller ticks, down to a microsecond.
    positive(fail, "plant.time_step", scenario.plant.time_step, upper=0.1, least=1e-6)
    if scenario.plant.time_step > scenario.control_period:
        # A servo slower than the controller reads one stale state for several ticks and drops
        # all commands but one of them.
        fail(
            "plant.time_step",
            f"{scenario.plant.time_step:g} s is longer than control_period "
            f"({scenario.control_period:g} s); the plant (the robot's servo) must step at least "
            "as often as the controller ticks (e.g. --set "
            f"plant.time_step={scenario.control_period:g})",
        )
    if scenario.plant.mode not in PLANT_MODES:
        fail("plant.mode", f"must be {format_choices(PLANT_MODES)}; got {scenario.plant.mode!r}")
    non_negative(fail, "plant.state_timeout", scenario.plant.state_timeout, upper=1.0)
    positive(fail, "plant.first_state_timeout", scenario.plant.first_state_timeout, upper=600.0)
    for name in ("state_channel", "command_channel"):
        if not getattr(scenario.plant, name):
            fail(f"plant.{name}", "an LCM channel name is needed")
    lcm_url(fail, "plant.lcm_url", scenario.plant.lcm_url)
    if scenario.plant.step_from:
        from vf_drake.controller import STEP_FROM

        choice(fail, "plant.step_from", scenario.plant.step_from, STEP_FROM)
    positive(fail, "plant.resync_steps", scenario.plant.resync_steps, upper=1000.0)
    choice(fail, "plant.pacing", scenario.plant.pacing, PACINGS)
    check_trials(fail, scenario.trials, scenario.seed)
    # A factor up to 1: as rate_limits, it may only tighten the model's velocity limits.
    positive(fail, "robot.rate_scale", scenario.robot.rate_scale, upper=1.0)
    pose(fail, "robot.base_pose", scenario.robot.base_pose)
    for key, phantom in scenario.phantoms.items():
        pose(fail, f"phantoms.{key}.pose", phantom.pose)
    for joint, rate in scenario.robot.rate_limits.items():
        positive(fail, f"robot.rate_limits.{joint}", rate, upper=1e3)
    non_negative(fail, "robot.regularization", scenario.robot.regularization, upper=1.0)
    non_negative(fail, "noise.encoder", scenario.noise.encoder, upper=0.01)
    for name, value in dataclasses.asdict(scenario.plant.pd).items():
        positive(fail, f"plant.pd.{name}", value, upper=1e9)
    scenario.safety.check(fail, "safety.")
    from vf_drake.program import SOLVERS

    if scenario.solver not in SOLVERS:
        fail("solver", f"must be {format_choices(SOLVERS)}; got {scenario.solver!r}")
    from vf_drake.scene import check_model_reference

    base = ScenarioFolder(scenario)
    check_model_reference(scenario.robot.model, "robot.model", origin, base)
    if scenario.tool.model:
        check_model_reference(scenario.tool.model, "tool.model", origin, base)
    for key, phantom in scenario.phantoms.items():
        check_model_reference(phantom.model, f"phantoms.{key}.model", origin, base)
    names = [f.name for f in scenario.task_frames]
    for i, frame in enumerate(scenario.task_frames):
        if not frame.name or not frame.frame:
            fail(f"task_frames[{i}]", "needs both 'name' and 'frame'")
        if names.count(frame.name) > 1:
            fail(f"task_frames[{i}].name", f"'{frame.name}' is used twice")
        vector(fail, f"task_frames[{i}].axis", frame.axis, nonzero=True)
        pose(fail, f"task_frames[{i}].offset", frame.offset, in_world=False)
    for joint, value in scenario.robot.initial_positions.items():
        if not math.isfinite(value):
            fail(f"robot.initial_positions.{joint}", f"must be finite; got {value!r}")
    scenario.input.check(fail)
    scenario.surgeon.check(fail)
    scenario.task.check(fail, names)
    clear = [k.name for k in scenario.keep_clear]
    for i, entry in enumerate(scenario.keep_clear):
        entry.check(fail, f"keep_clear[{i}].")
        if clear.count(entry.name) > 1:
            fail(f"keep_clear[{i}].name", f"'{entry.name}' is used twice")


def scenario_task_names() -> list[str]:
    """The YAML tags a scenario's ``task`` may carry, e.g. ``!VirtualRcmTask``."""
    return task_config_names()
