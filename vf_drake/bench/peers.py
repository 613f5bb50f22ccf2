"""Part (c) of the benchmark: vf_drake and its peers on the equivalent problem, in one run.

The problem: the Steady Hand's tool tip starts at the centre of a ball of radius ε (0.1 mm) and
the user commands it straight out of the ball at 10 mm/s, tick after tick, with no rotation. A
closed loop of N ticks at 1 kHz is run for each of several push directions; each method's step
moves the robot (q ← q + Δq) and the tip is then measured with Drake's kinematics. Reported per
method: the median and p99 of its tick (from the measured q to Δq: kinematics, problem update,
solve, checks) and the largest distance beyond ε the tip reaches.

* ``vf_drake`` (``ours``): :class:`~vf_drake.problem.VirtualFixtureProblem` with the exact ball
  (a Lorentz cone) and the user's input followed (``BallFixtures``), as a scenario runs it: the
  objective's minimiser, then the active-set step (the ball held on its sphere), Clarabel when
  neither is the optimum — ``solver_call_share`` says how often it was; ``ours_polyhedral`` is
  the same with the 32-facet ball mink gets; ``ours_free`` follows the input with no ball
  (:class:`~vf_drake.fixtures.follow_input.FollowInput` on all six components, the joint box
  its only bound): DiffIK's problem.
* ``drake_diffik``: ``DoDifferentialInverseKinematics`` (its default OSQP) following the same
  velocity with the plant's position and velocity limits — it has no fixture, so the tip
  leaves the ball freely.
* ``mink``: ``solve_ik`` with a FrameTask, the same 32-facet polyhedral ball as a Limit, and
  joint position and velocity limits (:mod:`vf_drake.bench.mink`), on an MJCF export of the
  same plant. Skipped with a message when mink is not installed (extra ``bench``). Its facets
  are tangent to the sphere, as ``ours_polyhedral``'s: both let the tip out to the
  polyhedron's vertices, circumradius · ε (1.13 ε at 32 facets) — the polyhedron's reach, not
  either method's fault.
* ``mink_inscribed``: the same, with the polyhedron shrunk by its circumradius so that its
  vertices lie on the sphere: mink's own way of holding the ball, within its linearisation.

Directions: the polyhedron's farthest vertices (where tangent facets let a frame furthest out)
and directions spread over the sphere. The methods take turns, direction by direction, so that
the machine's load falls on all alike. Each peer's ratio is ours/peer of the median tick time,
against ours on that peer's problem (:data:`EQUIVALENT`): ``ours_free`` for DiffIK,
``ours_polyhedral`` for mink (the same rows, like for like), ``ours`` (the ball held exactly)
for mink with the inscribed polyhedron (both holding the ball).

Most of each push's ticks sit on the bound (the tip reaches it in about ten ticks of its 300):
the ratios describe that regime, where a fixture does its work.
"""

import time

import numpy as np
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
)

from vf_drake.bench.setup import PERIOD, BallFixtures, BenchRobot, TimingStats
from vf_drake.errors import VfDrakeError
from vf_drake.fixtures.follow_input import FollowInput
from vf_drake.polyhedra import circumradius, spread_sphere_facets
from vf_drake.problem import VirtualFixtureProblem
from vf_drake.simulation import Kinematics

#: Facets of the polyhedral ball the peers (and ``ours_polyhedral``) hold.
PEER_FACETS = 32
#: The user's push speed (m/s).
PUSH_SPEED = 0.01
#: Which of our methods solves each peer's problem: DiffIK has no bound; mink holds the same
#: tangent polyhedron as ``ours_polyhedral``, or one inscribed in the ball, which ours holds
#: exactly.
EQUIVALENT = {"drake_diffik": "ours_free", "mink": "ours_polyhedral", "mink_inscribed": "ours"}
#: Our methods, each reported apart from the peers.
OURS = ("ours", "ours_polyhedral", "ours_free")


def PushDirections(facets: np.ndarray, num_vertices: int, num_spread: int) -> np.ndarray:
    """Unit push directions: the ``num_vertices`` farthest vertices of ``{e : F e ≤ 1}``, then
    ``num_spread`` directions spread over the sphere; shape (num_vertices + num_spread, 3)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(facets)
    vertices = hull.equations[:, :-1] / -hull.equations[:, -1:]
    order = np.argsort(-np.linalg.norm(vertices, axis=1))
    farthest = vertices[order[:num_vertices]]
    spread = spread_sphere_facets(max(num_spread, 4))[:num_spread]
    directions = np.vstack((farthest, spread))
    return directions / np.linalg.norm(directions, axis=1, keepdims=True)


def MeasurePeers(
    robot: BenchRobot,
    *,
    ticks: int,
    num_vertices: int,
    num_spread: int,
    warmup: int,
    progress=print,
) -> dict:
    """Runs the closed loops for every method and returns the benchmark's peer section.

    Args:
        robot: The benchmark robot.
        ticks: N, ticks per push direction.
        num_vertices, num_spread: Push directions (see :func:`PushDirections`).
        warmup: Untimed ticks of each method before its loops.
        progress: Called with one line per method.

    Returns:
        ``{"ours": METHOD, "ours_polyhedral": METHOD, "ours_free": METHOD,
        "peers": {name: METHOD + "ratio", "compared_with"}, "skipped": {name: reason},
        "problem": {...}}`` where METHOD is ``{"median_us", "p99_us", "max_violation" (m),
        "max_violation_ratio" (of ε), "violation_ratio_by_direction", "holds", "ticks"}``,
        ours also with ``"solver_call_share"`` (timed ticks on which Clarabel ran), and
        ``ratio`` is the median of ours on the peer's problem (``compared_with``, one of
        :data:`OURS`) over the peer's.
    """
    fixtures = BallFixtures(robot.frame, robot.p_WF0)
    tolerance = fixtures[0].tolerance
    facets = spread_sphere_facets(PEER_FACETS)
    directions = PushDirections(facets, num_vertices, num_spread)
    methods = {
        "ours": _OursStep(robot, BallFixtures(robot.frame, robot.p_WF0)),
        "ours_polyhedral": _OursStep(
            robot,
            BallFixtures(robot.frame, robot.p_WF0, representation="polyhedral", facets=facets),
        ),
        "ours_free": _OursStep(robot, [FollowInput("follow", robot.frame)]),
        "drake_diffik": _DiffIkStep(robot),
    }
    skipped = {}
    try:
        from vf_drake.bench.mink import MinkStep
    except ImportError as e:
        skipped["mink"] = f"mink is not installed ({e}); install the extra: pip install '.[bench]'"
        progress(f"  peers: skipping mink: {skipped['mink']}")
    else:
        methods["mink"] = MinkStep(robot, facets, tolerance, PERIOD)
        # Vertices on the sphere: the polyhedron inside the ball.
        inscribed = tolerance / circumradius(facets)
        methods["mink_inscribed"] = MinkStep(robot, facets, inscribed, PERIOD)

    # Interleaved — every method's loop for one direction, then the next direction — so that
    # a change in the machine's load falls on all methods alike.
    loops = {name: _ClosedLoop(robot, step, tolerance) for name, step in methods.items()}
    first = directions[0]
    for loop in loops.values():
        loop.Warmup(first, warmup)
    for d in directions:
        for loop in loops.values():
            loop.Push(d, ticks)
    results = {}
    for name, loop in loops.items():
        results[name] = r = loop.Summary()
        progress(
            f"  peers {name:<16} median {r['median_us']:7.1f} µs  p99 {r['p99_us']:8.1f} µs  "
            f"beyond ε {r['max_violation'] * 1e6:9.3f} µm ({100 * r['max_violation_ratio']:.1f}%)"
        )
    ours = {name: results.pop(name) for name in OURS}
    for name, summary in ours.items():
        calls = methods[name].solver_calls[-summary["ticks"] :]
        summary["solver_call_share"] = float(np.mean(calls))
    for name, r in results.items():
        r["compared_with"] = EQUIVALENT[name]
        r["ratio"] = ours[EQUIVALENT[name]]["median_us"] / r["median_us"]
    return {
        **ours,
        "peers": results,
        "skipped": skipped,
        "problem": {
            "robot": "steady_hand (7 joints) + straight_tool, frame tool_tip",
            "tolerance_m": tolerance,
            "facets": PEER_FACETS,
            "push_speed_m_per_s": PUSH_SPEED,
            "period_s": PERIOD,
            "ticks_per_direction": ticks,
            "directions": directions.tolist(),
        },
    }


class _ClosedLoop:
    """One method's closed loops: pushes the tip out of the ball, one direction at a time."""

    def __init__(self, robot, step, tolerance):
        self.robot = robot
        self.step = step
        self.tolerance = tolerance
        self.kinematics = Kinematics(robot.plant)
        self.times = []
        self.by_direction = []
        self.holds = 0

    def Warmup(self, direction, ticks: int) -> None:
        """Untimed steps from q0 (the robot does not move)."""
        V = np.concatenate((np.zeros(3), direction * PUSH_SPEED))
        for _ in range(ticks):
            self.step(self.robot.q0, V)

    def Push(self, direction, ticks: int) -> None:
        """``ticks`` steps from q0 along ``direction``, each moving the robot, timed."""
        robot = self.robot
        V = np.concatenate((np.zeros(3), direction * PUSH_SPEED))
        q = robot.q0.copy()
        worst = 0.0
        for _ in range(ticks):
            dq, elapsed_us, moved = self.step(q, V)
            self.times.append(elapsed_us)
            self.holds += not moved
            q = q + dq
            p_WF = self.kinematics(robot.frame, q).p_WF
            worst = max(worst, float(np.linalg.norm(p_WF - robot.p_WF0)) - self.tolerance)
        self.by_direction.append(worst / self.tolerance)

    def Summary(self) -> dict:
        stats = TimingStats(self.times)
        violation = max(self.by_direction) * self.tolerance
        return {
            "median_us": stats["median_us"],
            "p99_us": stats["p99_us"],
            "max_violation": violation,
            "max_violation_ratio": violation / self.tolerance,
            "violation_ratio_by_direction": self.by_direction,
            "holds": int(self.holds),
            "ticks": stats["samples"],
        }


class _OursStep:
    """One vf_drake tick: ``VirtualFixtureProblem.Solve`` (kinematics, rows, solve, checks)."""

    def __init__(self, robot, fixtures):
        self.problem = VirtualFixtureProblem(
            robot.plant, fixtures, joint_limits=robot.joint_limits, command_frame=robot.frame
        )
        self.solver_calls = []  # per tick, warm-up included

    def __call__(self, q, V):
        start = time.perf_counter()
        result = self.problem.Solve(q, V, PERIOD)
        elapsed = (time.perf_counter() - start) * 1e6
        self.solver_calls.append(result.report.solver_called)
        return result.report.dq, elapsed, result.report.moves


class _DiffIkStep:
    """One ``DoDifferentialInverseKinematics`` tick on the same plant and frame, no fixture."""

    def __init__(self, robot: BenchRobot):
        plant = robot.plant
        frame = plant.GetFrameByName(robot.frame.parent_frame)
        if not robot.frame.X_PF.IsExactlyIdentity():
            raise VfDrakeError("the DiffIK peer needs a task frame that is a plant frame")
        n = plant.num_positions()
        params = DifferentialInverseKinematicsParameters(n, n)
        params.set_time_step(PERIOD)
        limits = robot.joint_limits
        params.set_joint_position_limits((limits.lower, limits.upper))
        params.set_joint_velocity_limits((-limits.rate, limits.rate))
        self.plant = plant
        self.frame = frame
        self.params = params
        self.context = plant.CreateDefaultContext()
        self.zero = np.zeros(n)

    def __call__(self, q, V):
        start = time.perf_counter()
        self.plant.SetPositions(self.context, q)
        result = DoDifferentialInverseKinematics(
            self.plant, self.context, V, self.frame, self.params
        )
        elapsed = (time.perf_counter() - start) * 1e6
        if result.status != DifferentialInverseKinematicsStatus.kSolutionFound:
            return self.zero, elapsed, False
        return result.joint_velocities * PERIOD, elapsed, True
