"""What the benchmark's parts share: the robot they solve for, the ball problem, timing statistics.

The per-tick problem of the paper's timing sentence has 7 decision variables: the Steady Hand's
7 joints. :func:`LoadBenchRobot` builds it from the shipped virtual-RCM scenario (robot, straight
tool, phantom; its q0 and joint limits), so the benchmark solves for the same plant the
applications run on. :func:`BallFixtures` is the problem every part times: a VF1 ball of radius
ε around a point on the tool tip, with the user's input followed everywhere else.
"""

from dataclasses import dataclass

import numpy as np

from vf_drake.fixtures import FollowInput, JointLimits, StayOnPoint
from vf_drake.kinematics import TaskFrame

#: The scenario whose plant the solve table and the peers use.
BENCH_SCENARIO = "virtual_rcm.yaml"
#: The task frame the ball bounds.
BENCH_FRAME = "tool_tip"
#: ε of the benchmark's VF1 ball (m): the paper's 0.1 mm.
BALL_TOLERANCE = 1e-4
#: The control period of every benchmark tick (s): 1 kHz.
PERIOD = 1e-3


@dataclass
class BenchRobot:
    """The plant and start the benchmark solves for.

    Attributes:
        plant: The controller's MultibodyPlant (Steady Hand + straight tool + phantom).
        q0: The start configuration (rad or m), shape (7,).
        frame: The tool-tip task frame.
        joint_limits: Position and rate limits and W_q, as the scenario sets them.
        p_WF0: The tool tip at q0 (m), shape (3,): the centre of the benchmark's ball.
    """

    plant: object
    q0: np.ndarray
    frame: TaskFrame
    joint_limits: JointLimits
    p_WF0: np.ndarray


def LoadBenchRobot() -> BenchRobot:
    """Builds the Steady Hand of ``diagrams/virtual_rcm.yaml`` and its tool tip at q0."""
    from vf_drake.cli import DIAGRAMS_DIR
    from vf_drake.diagram import ControlJointLimits, MakeControlModel
    from vf_drake.scenario import LoadScenario
    from vf_drake.simulation import Kinematics

    scenario = LoadScenario(DIAGRAMS_DIR / BENCH_SCENARIO)
    model = MakeControlModel(scenario)
    frame = model.task_frames[BENCH_FRAME]
    limits = ControlJointLimits(scenario, model.plant)
    p_WF0 = Kinematics(model.plant)(frame, model.q0).p_WF.copy()
    return BenchRobot(model.plant, model.q0.copy(), frame, limits, p_WF0)


def BallFixtures(
    frame: TaskFrame,
    center_W,
    *,
    representation: str = "exact",
    facets=None,
    tolerance: float = BALL_TOLERANCE,
) -> list:
    """The benchmark's fixtures: a VF1 ball on ``frame`` and the user's rotation followed.

    The ball follows the user's input inside it (``bounded_nominal="follow"``), so the objective
    is ‖J_WF Δq − V_user h‖² over all six components — a peer's frame task — and only the bound
    keeps the frame in the ball.

    Args:
        frame: The bounded task frame.
        center_W: The ball's centre in world (m), shape (3,).
        representation: ``"exact"`` (Lorentz cone) or ``"polyhedral"``.
        facets: For ``"polyhedral"``: explicit (k, 3) facet normals, or the paper's (n, m).
        tolerance: ε (m).
    """
    ball = StayOnPoint(
        "ball",
        frame,
        center_W,
        tolerance=tolerance,
        representation=representation,
        facets=facets,
        bounded_nominal="follow",
    )
    return [ball, FollowInput("rotation", frame, components="rotation")]


def TimingStats(samples_us) -> dict:
    """``{"median_us", "p99_us", "samples"}`` of a sequence of times (µs)."""
    samples = np.asarray(samples_us, dtype=float)
    if samples.size == 0:
        return {"median_us": None, "p99_us": None, "samples": 0}
    return {
        "median_us": float(np.median(samples)),
        "p99_us": float(np.percentile(samples, 99)),
        "samples": int(samples.size),
    }
