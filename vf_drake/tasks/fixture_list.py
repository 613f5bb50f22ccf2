"""A task that is just a list of fixtures, with a constant (or back-and-forth) intent."""

import math
from dataclasses import dataclass, field

import numpy as np

from vf_drake.checks import MIN_PERIOD, non_negative, task_frame, vector
from vf_drake.fixture_config import BuildFixture, FixtureConfig
from vf_drake.problem import Phase
from vf_drake.tasks.base import Task


@dataclass
class FixtureListTask:
    """Fixtures given one by one in the scenario.

    Attributes:
        fixtures: The fixtures (see :class:`vf_drake.fixture_config.FixtureConfig`).
        command_frame: The task frame the user commands; empty means the first fixture's.
        velocity: The surgeon's intended velocity of the command frame in world (m/s).
        angular_velocity: The intended angular velocity in world (rad/s).
        reverse_period: If > 0, the intent reverses every this many seconds (s).
    """

    fixtures: list[FixtureConfig] = field(default_factory=list)
    command_frame: str = ""
    velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    angular_velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    reverse_period: float = 0.0

    def check(self, fail, frame_names) -> None:
        if not self.fixtures:
            fail("task.fixtures", "a FixtureListTask needs at least one fixture")
        names = [f.name for f in self.fixtures]
        for i, f in enumerate(self.fixtures):
            task_frame(fail, f"task.fixtures[{i}].frame", f.frame, frame_names)
            if names.count(f.name) > 1:
                fail(f"task.fixtures[{i}].name", f"'{f.name}' is used twice")
        vector(fail, "task.velocity", self.velocity)
        vector(fail, "task.angular_velocity", self.angular_velocity)
        non_negative(fail, "task.reverse_period", self.reverse_period)
        if 0 < self.reverse_period < MIN_PERIOD:  # 1e-300 s: the intent reverses every tick
            fail(
                "task.reverse_period",
                f"must be 0 (never) or ≥ {MIN_PERIOD:g}; got {self.reverse_period!r}",
            )


class FixtureList(Task):
    """Runs the fixtures of a :class:`FixtureListTask` in one phase."""

    config_type = FixtureListTask

    def __init__(self, config, context):
        super().__init__(config, context)
        self._fixtures = [
            BuildFixture(f, context, field_name=f"task.fixtures[{i}]")
            for i, f in enumerate(config.fixtures)
        ]
        name = config.command_frame or config.fixtures[0].frame
        self._command_frame = context.frame(name, field="task.command_frame")
        self._intent = np.r_[config.angular_velocity, config.velocity]

    def phases(self):
        return [Phase("fixtures", self._fixtures)]

    def command_frame(self):
        return self._command_frame

    def intent(self, t, kinematics, phase):
        period = self.config.reverse_period
        if period > 0 and math.floor(t / period) % 2 == 1:
            return -self._intent
        return self._intent
