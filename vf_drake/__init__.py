"""vf_drake: virtual fixtures for surgical robots (Li, Kapoor & Taylor) as Drake systems.

The pieces, from the inside out:

* :class:`TaskFrame` — a frame on a robot body, with the axis the fixtures constrain;
* the fixtures (:mod:`vf_drake.fixtures`) — the paper's five primitives and joint limits;
* :class:`FixtureProgram` — the per-tick problem in Drake's MathematicalProgram, built once;
* :class:`VirtualFixtureProblem` — kinematics + fixtures + program, callable without a Diagram;
* :class:`VirtualFixtureController` — the LeafSystem wired into a Diagram.
"""

from vf_drake.controller import VirtualFixtureController
from vf_drake.errors import (
    FixtureError,
    ModelError,
    ScenarioError,
    SimulationError,
    SolverError,
    VfDrakeError,
)
from vf_drake.fixtures import (
    Fixture,
    FixtureRows,
    FollowInput,
    JointLimits,
    KeepClear,
    Line,
    MaintainDirection,
    MoveAlongLine,
    OnlyCloser,
    PassThroughPoint,
    RotateAroundLine,
    SlowAtTurns,
    StayAbovePlane,
    StayOnPoint,
)
from vf_drake.kinematics import FrameKinematics, TaskFrame, TaskFrameEvaluator
from vf_drake.problem import Goal, Phase, TickResult, VirtualFixtureProblem
from vf_drake.program import FixtureProgram
from vf_drake.safety import SafetyLimits, Status, TickReport

__all__ = [
    "Fixture",
    "FixtureError",
    "FixtureProgram",
    "FixtureRows",
    "FollowInput",
    "FrameKinematics",
    "Goal",
    "JointLimits",
    "KeepClear",
    "Line",
    "MaintainDirection",
    "ModelError",
    "MoveAlongLine",
    "OnlyCloser",
    "PassThroughPoint",
    "Phase",
    "RotateAroundLine",
    "SafetyLimits",
    "ScenarioError",
    "SimulationError",
    "SlowAtTurns",
    "SolverError",
    "Status",
    "StayAbovePlane",
    "StayOnPoint",
    "TaskFrame",
    "TaskFrameEvaluator",
    "TickReport",
    "TickResult",
    "VfDrakeError",
    "VirtualFixtureController",
    "VirtualFixtureProblem",
]
