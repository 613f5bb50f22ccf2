"""Property tests (hypothesis): no tick ever commands a wrong motion (issue 9).

For random robot configurations (inside, at and beyond the joint limits; on the serial arm's
singular families), random fixture sets (every fixture type, exact and polyhedral, approach and
strict, conflicting and infeasible ones) and random user inputs (NaN, ±inf, 1e300, huge, tiny,
flagged invalid), every tick of :meth:`VirtualFixtureProblem.Solve` must

* command a finite step of the right shape;
* keep q + Δq inside the joint position limits (a joint already outside may only come back)
  and |Δq| ≤ q̇_max h;
* either satisfy every hard bound after the step on the linearised model, to the tolerance the
  program enforces, or hold (Δq = 0) with a non-OK status, a one-line reason, the cause the
  input calls for, and — for infeasible, violated, near-singular and residual holds — the
  fixtures involved.

The bounds are re-checked here from each fixture's own rows, independently of the program's
checks. A step found without the solver (the objective's minimiser, the active-set step) must
also be the solver's optimum: no worse an objective than Clarabel's answer. Every property
runs with ``derandomize=True``: CI runs the same examples every time. Each test also checks
that its examples reach both outcomes (moves and holds of several kinds), so that no property
holds vacuously.
"""

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from vf_drake import (
    FollowInput,
    JointLimits,
    MaintainDirection,
    MoveAlongLine,
    RotateAroundLine,
    Status,
    StayAbovePlane,
    StayOnPoint,
    TaskFrame,
    VirtualFixtureProblem,
)
from vf_drake.fixtures import Line, PassThroughPoint
from vf_drake.fixtures.base import BOUNDED_NOMINALS, RECOVERIES
from vf_drake.fixtures.only_closer import OnlyCloser
from vf_drake.geometry import perpendicular_basis
from vf_drake.kinematics import TaskFrameEvaluator
from vf_drake.model_paths import MakeParser
from vf_drake.polyhedra import facets_for
from vf_drake.program import RATCHET_FRACTION

from mixed_arm import make_mixed_arm
from step_objective import objective


def _settings(examples: int):
    """Reproducible settings: the same examples on every run, nothing written to disk."""
    return settings(
        max_examples=examples,
        derandomize=True,
        database=None,
        deadline=None,
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


#: Holds whose report must name the fixtures involved.
NAMING_STATUSES = {
    Status.INFEASIBLE,
    Status.BOUND_VIOLATED,
    Status.NEAR_SINGULAR,
    Status.RESIDUAL_TOO_LARGE,
}
PERIODS = [1e-4, 1e-3, 4e-3, 0.04, 0.15]
POSITION_OFFSETS = [0.0, 1e-9, 1e-6, 5e-5, 2e-4, 1e-3, 2e-2]
POSITION_TOLERANCES = [0.0, 1e-9, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2]
ANGLE_OFFSETS = [0.0, 1e-7, 1e-3, 3e-3, 0.05, 0.5, math.pi - 1e-4, math.pi]
ANGLE_TOLERANCES = [0.0, 1e-6, 1e-4, math.radians(0.2), 0.05, 0.3]
#: Absurd entries of a user input: non-finite, overflowing, huge and sub-normal.
ABSURD_VALUES = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1.7e308, 1e6, 5e-324, -1e-300]
FIXTURE_KINDS = (
    "StayOnPoint",
    "MaintainDirection",
    "MoveAlongLine",
    "RotateAroundLine",
    "StayAbovePlane",
    "PassThroughPoint",
    "OnlyCloser",
    "FollowInput",
)


# ---------------------------------------------------------------------------------- robots


class Robot:
    """A plant, its task frames and limits, and kinematics at any q for the checks."""

    def __init__(self, plant, frames):
        self.plant = plant
        self.frames = {f.name: f for f in frames}
        self.limits = JointLimits.FromPlant(plant)
        self.n = plant.num_positions()
        self._context = plant.CreateDefaultContext()
        self._evaluators = {f.name: TaskFrameEvaluator(plant, f) for f in frames}

    def kinematics(self, q) -> dict:
        """Every task frame's FrameKinematics at q, by name."""
        self.plant.SetPositions(self._context, q)
        return {name: ev.Calc(self._context) for name, ev in self._evaluators.items()}


def _arm_with_tool(robot_url: str) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    parser = MakeParser(plant)
    (robot,) = parser.AddModels(url=robot_url)
    (tool,) = parser.AddModels(url="package://vf_drake/tools/straight_tool.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", robot))
    plant.WeldFrames(
        plant.GetFrameByName("tool_flange", robot), plant.GetFrameByName("tool", tool)
    )
    plant.Finalize()
    return plant


@pytest.fixture(scope="module")
def mixed():
    # Two frames on the tool, 50 mm apart along its axis: the input is shifted between them.
    frames = [
        TaskFrame("tip", "tool"),
        TaskFrame("shaft", "tool", RigidTransform([0.0, 0.0, -0.05])),
    ]
    return Robot(make_mixed_arm(), frames)


@pytest.fixture(scope="module")
def serial():
    plant = _arm_with_tool("package://vf_drake/serial_arm/serial_arm.sdf")
    return Robot(plant, [TaskFrame("tip", "tool_tip"), TaskFrame("shaft", "tool_shaft")])


@pytest.fixture(scope="module")
def steady_hand():
    plant = _arm_with_tool("package://vf_drake/steady_hand/steady_hand.sdf")
    return Robot(plant, [TaskFrame("tip", "tool_tip"), TaskFrame("shaft", "tool_shaft")])


# ------------------------------------------------------------------------------ strategies
#
# The structure of a case (which kinds, which tolerances, which absurd values, which joints at
# their limits) is drawn by hypothesis, so a failure shrinks to a small readable case; the
# continuous values (joint angles inside the limits, directions, input speeds) come from a
# numpy generator seeded by one drawn integer, which keeps an example at ~30 draws (~1 ms).

SEEDS = st.integers(0, 2**32 - 1)
BOOLEANS = st.booleans()
PICK = {
    "period": st.sampled_from(PERIODS),
    "valid": st.sampled_from([True, True, True, True, False]),
    "relax": st.sampled_from([False, False, False, True]),
    "q_kind": st.sampled_from(["inside", "at_limits", "beyond_limits"]),
    "q_kind_singular": st.sampled_from(["inside", "at_limits", "beyond_limits", "singular"]),
    "limit": st.sampled_from(["keep", "keep", "lower", "upper"]),
    "past": st.sampled_from([1e-12, 1e-6, 1e-3, 0.05, 1e300]),
    "near_zero": st.sampled_from([0.0, 1e-12, -1e-9, 1e-6, -1e-4, 1e-3]),
    "v_kind": st.sampled_from(["normal", "normal", "normal", "tiny", "absurd"]),
    "tiny": st.sampled_from([1e-300, 1e-12, 0.0]),
    "absurd": st.sampled_from(ABSURD_VALUES),
    "absurd_count": st.integers(1, 3),
    "component": st.integers(0, 5),
    "size": st.integers(1, 4),
    "kind": st.sampled_from(FIXTURE_KINDS),
    "measure": st.sampled_from(
        ["StayOnPoint", "MaintainDirection", "MoveAlongLine", "PassThroughPoint"]
    ),
    "offset": st.sampled_from(POSITION_OFFSETS),
    "angle_offset": st.sampled_from(ANGLE_OFFSETS),
    "ptol": st.sampled_from(POSITION_TOLERANCES),
    "atol": st.sampled_from(ANGLE_TOLERANCES),
    "band": st.sampled_from([None, *POSITION_TOLERANCES]),
    "cone": st.sampled_from([1e-3, math.radians(15), math.pi / 2, math.pi - 1e-3]),
    "depth": st.sampled_from([-0.03, 0.0, 0.01]),
    "correction_time": st.sampled_from([0.0, 0.01]),
    "weight": st.sampled_from([0.1, 1.0, 10.0]),
    "recovery": st.sampled_from(RECOVERIES),
    "nominal": st.sampled_from(BOUNDED_NOMINALS),
    "facets2": st.sampled_from([None, 4, 16]),
    "facets3": st.sampled_from([None, (3, 3)]),
    "speed": st.sampled_from([None, 0.0, 5.0]),
    "components": st.sampled_from(["all", "translation", "rotation"]),
}


def _unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _tilted(draw, rng, axis: np.ndarray) -> np.ndarray:
    """``axis`` turned by a drawn angle (0 to π: also opposite) about a random perpendicular."""
    angle = draw(PICK["angle_offset"])
    phi = rng.uniform(0.0, 2.0 * math.pi)
    B = perpendicular_basis(axis)
    w = B[:, 0] * math.cos(phi) + B[:, 1] * math.sin(phi)
    return axis * math.cos(angle) + w * math.sin(angle)


def _configuration(draw, rng, robot: Robot, singular_families) -> np.ndarray:
    """q inside the limits, exactly at some of them, beyond one, or on a singular family."""
    lower, upper = robot.limits.lower, robot.limits.upper
    q = rng.uniform(lower, upper)
    kind = draw(PICK["q_kind_singular" if singular_families else "q_kind"])
    if kind == "at_limits":
        for i in range(robot.n):
            q[i] = {"keep": q[i], "lower": lower[i], "upper": upper[i]}[draw(PICK["limit"])]
    elif kind == "beyond_limits":
        i = draw(st.integers(0, robot.n - 1))
        past = draw(PICK["past"])
        q[i] = upper[i] + past if draw(BOOLEANS) else lower[i] - past
    elif kind == "singular":
        for i in draw(st.sampled_from(singular_families)):
            q[i] = draw(PICK["near_zero"])
    return q


def _user_input(draw, rng) -> np.ndarray:
    """[ω; v]: mostly in range, some just over it, some tiny, some absurd or non-finite."""
    V = np.r_[rng.uniform(-1.2, 1.2, 3), rng.uniform(-0.06, 0.06, 3)]
    kind = draw(PICK["v_kind"])
    if kind == "tiny":
        V = V * draw(PICK["tiny"])
    elif kind == "absurd":
        for _ in range(draw(PICK["absurd_count"])):
            V[draw(PICK["component"])] = draw(PICK["absurd"])
    return V


@st.composite
def user_inputs(draw) -> np.ndarray:
    return _user_input(draw, np.random.default_rng(draw(SEEDS)))


def _common(draw, dimension: int) -> dict:
    kw = {
        "weight": draw(PICK["weight"]),
        "recovery": draw(PICK["recovery"]),
        "bounded_nominal": draw(PICK["nominal"]),
    }
    if dimension >= 2 and draw(BOOLEANS):
        kw["representation"] = "polyhedral"
        facets = draw(PICK["facets2" if dimension == 2 else "facets3"])
        if facets is not None:
            kw["facets"] = facets
    speed = draw(PICK["speed"])
    if speed is not None:
        kw["correction_speed"] = speed
    return kw


def _fixture(draw, rng, kind: str, name: str, frame: TaskFrame, k):
    """One fixture of ``kind`` on ``frame``, its target drawn relative to the kinematics k."""

    def offset():
        return _unit(rng) * draw(PICK["offset"])

    if kind == "StayOnPoint":
        target = k.p_WF + offset()
        return StayOnPoint(name, frame, target, tolerance=draw(PICK["ptol"]), **_common(draw, 3))
    if kind == "MaintainDirection":
        hold_roll = draw(BOOLEANS)
        return MaintainDirection(
            name,
            frame,
            _tilted(draw, rng, k.axis_W),
            tolerance=draw(PICK["atol"]),
            hold_roll=hold_roll,
            **_common(draw, 3 if hold_roll else 2),
        )
    if kind == "MoveAlongLine":
        line = Line(k.p_WF + offset(), _unit(rng))
        return MoveAlongLine(name, frame, line, tolerance=draw(PICK["ptol"]), **_common(draw, 2))
    if kind == "RotateAroundLine":
        hold_roll = draw(BOOLEANS)
        return RotateAroundLine(
            name,
            frame,
            _unit(rng),
            angle=draw(PICK["cone"]),
            tolerance=draw(PICK["atol"]),
            hold_roll=hold_roll,
            **_common(draw, 2 if hold_roll else 1),
        )
    if kind == "StayAbovePlane":
        return StayAbovePlane(
            name,
            frame,
            k.p_WF + offset(),
            _unit(rng),
            on_plane_tolerance=draw(PICK["band"]),
            **_common(draw, 1),
        )
    if kind == "PassThroughPoint":
        port = k.p_WF + k.axis_W * draw(PICK["depth"]) + offset()
        return PassThroughPoint(
            name,
            frame,
            port,
            tolerance=draw(PICK["ptol"]),
            correction_time=draw(PICK["correction_time"]),
            **_common(draw, 2),
        )
    if kind == "OnlyCloser":
        measure = _fixture(draw, rng, draw(PICK["measure"]), f"{name}_measure", frame, k)
        return OnlyCloser(measure, name=name, weight=draw(PICK["weight"]))
    return FollowInput(name, frame, components=draw(PICK["components"]))


@st.composite
def ticks(draw, robot: Robot, singular_families=()):
    """One tick: (q, fixtures, V_user, h, input_valid, relax).

    1 to 4 fixtures of any kinds on any of the robot's task frames, their targets placed
    relative to the frames at q: on target, within or beyond the tolerance, or far off.
    """
    rng = np.random.default_rng(draw(SEEDS))
    q = _configuration(draw, rng, robot, singular_families)
    # A target is a real place (a fixture refuses one beyond 1e6 m): for a q absurdly beyond
    # its limits (1e300), the targets are placed at q brought to 1 beyond them.
    lower, upper = robot.limits.lower, robot.limits.upper
    kinematics = robot.kinematics(np.clip(q, lower - 1.0, upper + 1.0))
    frames = st.sampled_from(sorted(robot.frames))
    fixtures = []
    for i in range(draw(PICK["size"])):
        kind = draw(PICK["kind"])
        frame = draw(frames)
        fixtures.append(
            _fixture(draw, rng, kind, f"{kind}_{i}", robot.frames[frame], kinematics[frame])
        )
    V = _user_input(draw, rng)
    return q, fixtures, V, draw(PICK["period"]), draw(PICK["valid"]), draw(PICK["relax"])


# ------------------------------------------------------------------------------- the oracle


def bound_violations(robot: Robot, fixtures, q, dq, h, scale, tolerance) -> list[str]:
    """Fixtures whose linearised bound e = C Δq + d fails, beyond what the program accepts.

    Each fixture's rows are recomputed at q. The bound is ε (× the relax scale); a fixture
    with ``recovery="approach"`` that is already outside may keep its current error but not
    grow it (then only ``RATCHET_FRACTION`` of the tolerance is accepted).
    """
    kinematics = robot.kinematics(q)
    failing = []
    for f in fixtures:
        if f.bound_dimension == 0:
            continue
        rows = f.compute_rows(kinematics[f.frame.name], np.zeros(6), h)
        C, d = rows.bound_matrix, rows.bound_offset
        e = C @ dq + d
        allowed = tolerance
        approach = f.recovery == "approach"
        if f.bound_kind == "interval" or f.bound_dimension == 1:
            if f.bound_kind == "interval":
                lo, hi = f.interval()
                hi = hi * scale  # relaxing widens the band, never the plane itself
            else:
                hi = f.tolerance * scale
                lo = -hi
            lo, hi = np.full(len(d), lo), np.full(len(d), hi)
            if approach and (np.any(d < lo) or np.any(d > hi)):
                lo, hi = np.minimum(lo, d), np.maximum(hi, d)
                allowed = RATCHET_FRACTION * tolerance
            excess = float(max((lo - e).max(), (e - hi).max()))
        else:
            F = facets_for(len(d), f.facets) if f.representation == "polyhedral" else None
            radius = f.tolerance * scale
            if approach and _size(d, F) > radius:
                radius = _size(d, F)
                allowed = RATCHET_FRACTION * tolerance
            excess = _size(e, F) - radius
        if excess > allowed:
            failing.append(f"{f.name} by {excess:.3g}")
    return failing


def _size(e, F) -> float:
    """‖e‖ for the exact bound; max(F e) for the paper's facets F."""
    return float(np.linalg.norm(e)) if F is None else float((F @ e).max())


def expected_state_hold(q, limits, safety) -> Status | None:
    """The hold a joint read far beyond its range calls for, before the input is looked at."""
    margin = safety.max_limit_overrun * (limits.upper - limits.lower)
    if np.any((q < limits.lower - margin) | (q > limits.upper + margin)):
        return Status.STATE_OUT_OF_RANGE
    return None


def expected_input_hold(V, valid, safety) -> Status | None:
    """The hold a bad input calls for, before any fixture is looked at."""
    if not valid:
        return Status.INPUT_INVALID
    if not np.all(np.isfinite(V)):
        return Status.NON_FINITE
    with np.errstate(over="ignore"):
        speed, angular = np.linalg.norm(V[3:]), np.linalg.norm(V[:3])
    if speed > safety.max_input_speed or angular > safety.max_input_angular_speed:
        return Status.INPUT_OUT_OF_RANGE
    return None


def check_tick(robot: Robot, problem, fixtures, q, V, h, valid, relax, result) -> Status:
    """Asserts every safety property of one tick; returns its status."""
    report = result.report
    dq = np.asarray(report.dq, dtype=float)
    status = report.status
    assert isinstance(status, Status)
    assert dq.shape == (robot.n,)
    assert np.all(np.isfinite(dq)), dq

    # Joint rate and position limits, exactly (a few ulps of slack for q + Δq rounding).
    limits = robot.limits
    assert np.all(np.abs(dq) <= limits.rate * h), (np.abs(dq) - limits.rate * h).max()
    q_next = q + dq
    slack = 4 * np.spacing(np.maximum(np.abs(q), 1.0))
    inside = (q >= limits.lower) & (q <= limits.upper)
    assert np.all(q_next[inside] >= limits.lower[inside] - slack[inside]), q_next - limits.lower
    assert np.all(q_next[inside] <= limits.upper[inside] + slack[inside]), q_next - limits.upper
    assert np.all(dq[q > limits.upper] <= 0.0), "a joint beyond its upper limit went further"
    assert np.all(dq[q < limits.lower] >= 0.0), "a joint beyond its lower limit went further"

    names = {f.name for f in fixtures} | {"joint_limits"}
    cause = expected_state_hold(q, limits, problem.safety) or expected_input_hold(
        V, valid, problem.safety
    )
    if cause is not None:
        assert status == cause, (status, report.message)
    if status.moves:
        assert status == (Status.RELAXED if relax else Status.OK)
        scale = problem.safety.relax_scale if relax else 1.0
        failing = bound_violations(
            robot, fixtures, q, dq, h, scale, problem.safety.bound_tolerance
        )
        assert not failing, f"a moving tick ({status.name}) breaks the bounds of {failing}"
    else:
        np.testing.assert_array_equal(dq, 0.0)
        assert report.message and "\n" not in report.message
        assert set(report.fixtures) <= names, report.fixtures
        if status in NAMING_STATUSES:
            assert report.fixtures, f"{status.name} names no fixture: {report.message}"
        if status == Status.INFEASIBLE:
            # Δq = 0 meets the joint box, so an infeasible tick has a bound that excludes it.
            scale = problem.safety.relax_scale if relax else 1.0
            zero = np.zeros(robot.n)
            assert bound_violations(robot, fixtures, q, zero, h, scale, 0.0), report.message
    return status


def _solve_and_check(robot, case, counts):
    q, fixtures, V, h, valid, relax = case
    problem = VirtualFixtureProblem(
        robot.plant, fixtures, joint_limits=robot.limits, command_frame=robot.frames["tip"]
    )
    result = problem.Solve(q, V, h, relax=relax, input_valid=valid)
    counts[check_tick(robot, problem, fixtures, q, V, h, valid, relax, result)] += 1
    return problem, result


def _assert_both_outcomes(counts: Counter, examples: int, also=()):
    moved = counts[Status.OK] + counts[Status.RELAXED]
    assert sum(counts.values()) >= examples
    assert moved >= 0.15 * examples, counts
    for status in (Status.INPUT_INVALID, Status.NON_FINITE, *also):
        assert counts[status] > 0, (status.name, counts)


# ------------------------------------------------------------------------------ properties

# An absurd input overflows the input check's sums and norms (to inf or inf − inf = NaN, then
# refused): numpy's warnings about it are expected.
pytestmark = [
    pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning"),
    pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning"),
]

MIXED_EXAMPLES = 6000


def test_every_tick_on_the_mixed_arm_is_finite_limited_and_bounded_or_held(mixed):
    counts = Counter()

    @_settings(MIXED_EXAMPLES)
    @given(ticks(mixed))
    def property_(case):
        _solve_and_check(mixed, case, counts)

    property_()
    _assert_both_outcomes(
        counts,
        MIXED_EXAMPLES,
        also=(Status.INPUT_OUT_OF_RANGE, Status.INFEASIBLE, Status.STATE_OUT_OF_RANGE),
    )


#: The iiwa-like arm's singular families (0-based joints set near 0): straight up (2, 4, 6
#: zero: joints 1, 3, 5, 7 on one line), the stretched elbow (4) and the aligned wrist (6).
SERIAL_SINGULAR = ((1, 3, 5), (3,), (5,), (1, 3))
SERIAL_EXAMPLES = 2500


def test_every_tick_near_the_serial_arms_singularities_is_safe(serial):
    counts = Counter()

    @_settings(SERIAL_EXAMPLES)
    @given(ticks(serial, SERIAL_SINGULAR))
    def property_(case):
        _solve_and_check(serial, case, counts)

    property_()
    _assert_both_outcomes(counts, SERIAL_EXAMPLES, also=(Status.NEAR_SINGULAR,))


STEADY_HAND_EXAMPLES = 1500


def test_every_tick_at_the_steady_hands_joint_limits_is_safe(steady_hand):
    counts = Counter()

    @_settings(STEADY_HAND_EXAMPLES)
    @given(ticks(steady_hand))
    def property_(case):
        _solve_and_check(steady_hand, case, counts)

    property_()
    _assert_both_outcomes(counts, STEADY_HAND_EXAMPLES)


SEQUENCE_EXAMPLES = 400
SEQUENCE_TICKS = 20


def test_sequences_of_ticks_never_leave_the_joint_limits(mixed):
    """Twenty ticks from a random start with random inputs: q stays inside its limits."""
    counts = Counter()

    @_settings(SEQUENCE_EXAMPLES)
    @given(
        ticks(mixed),
        st.lists(user_inputs(), min_size=SEQUENCE_TICKS, max_size=SEQUENCE_TICKS),
    )
    def property_(case, inputs):
        q, fixtures, _, h, valid, relax = case
        problem = VirtualFixtureProblem(
            mixed.plant, fixtures, joint_limits=mixed.limits, command_frame=mixed.frames["tip"]
        )
        limits = mixed.limits
        started_inside = (q >= limits.lower) & (q <= limits.upper)
        for V in inputs:
            result = problem.Solve(q, V, h, relax=relax, input_valid=valid)
            counts[check_tick(mixed, problem, fixtures, q, V, h, valid, relax, result)] += 1
            q = q + result.report.dq
            assert np.all(q[started_inside] >= limits.lower[started_inside] - 1e-12)
            assert np.all(q[started_inside] <= limits.upper[started_inside] + 1e-12)

    property_()
    _assert_both_outcomes(counts, SEQUENCE_EXAMPLES * SEQUENCE_TICKS)


GARBAGE_EXAMPLES = 400


def test_non_finite_or_absurd_robot_states_hold(mixed):
    """A NaN, ±inf or far-out-of-range joint reading (an encoder fault: 10 m on a 0.4 m stage)
    never moves the robot, whatever the fixtures or input."""
    counts = Counter()
    absurd = [math.nan, math.inf, -math.inf, 10.0, -1e6, 1e300]

    @_settings(GARBAGE_EXAMPLES)
    @given(ticks(mixed), st.integers(0, 6), st.sampled_from(absurd))
    def property_(case, joint, value):
        q, fixtures, V, h, valid, relax = case
        q = q.copy()
        q[joint] = value
        problem = VirtualFixtureProblem(mixed.plant, fixtures, joint_limits=mixed.limits)
        result = problem.Solve(q, V, h, relax=relax, input_valid=valid)
        report = result.report
        expected = Status.NON_FINITE if not math.isfinite(value) else Status.STATE_OUT_OF_RANGE
        assert report.status == expected, report
        np.testing.assert_array_equal(report.dq, 0.0)
        assert report.message
        counts[report.status] += 1

    property_()
    assert sum(counts.values()) >= GARBAGE_EXAMPLES
    assert counts[Status.NON_FINITE] and counts[Status.STATE_OUT_OF_RANGE], counts


STEP_EXAMPLES = 3000

#: Clarabel held to its feasibility and optimality far beyond the controller's defaults.
TIGHT_CLARABEL = {
    "tol_gap_abs": 1e-12,
    "tol_gap_rel": 1e-12,
    "tol_feas": 1e-12,
    "tol_ktratio": 1e-10,
    "iterative_refinement_enable": True,
}


def test_a_step_found_without_the_solver_is_the_solvers_optimum(mixed):
    """Where the objective's minimiser or the active-set step answers, the solver agrees.

    Both are exact optima of the convex program (KKT); Clarabel's answer is the optimum to its
    tolerances, so the step found without it is never worse, beyond those tolerances. They are
    tightened for the reference: at the controller's own, Clarabel may leave a bound by ~1e-9
    (within ``bound_tolerance``) and so score lower than the exact optimum (a ratcheted cone at
    h = 0.1 ms: 5.9e-10 outside it, an objective 7.7e-5 lower).
    """
    counts = Counter()

    @_settings(STEP_EXAMPLES)
    @given(ticks(mixed))
    def property_(case):
        q, fixtures, V, h, valid, relax = case
        problem, result = _solve_and_check(mixed, case, Counter())
        report = result.report
        if not report.moves or report.solver_called:
            return
        solved = VirtualFixtureProblem(
            mixed.plant,
            fixtures,
            joint_limits=mixed.limits,
            command_frame=mixed.frames["tip"],
            unconstrained_first=False,
            solver_options=TIGHT_CLARABEL,
        )
        reference = solved.Solve(q, V, h, relax=relax, input_valid=valid).report
        counts["active set" if report.bound_active else "unconstrained"] += 1
        if not reference.moves:
            # The solver missed its own checks where the exact step did not (its tolerance).
            counts["solver held"] += 1
            return
        ours = objective(problem, q, V, h, report.dq)
        theirs = objective(problem, q, V, h, reference.dq)
        assert ours <= theirs * (1 + 1e-6) + 1e-18, (ours, theirs, report.bound_active)

    property_()
    # Both kinds of step were met, the active-set step often.
    assert counts["unconstrained"] > 0.05 * STEP_EXAMPLES, counts
    assert counts["active set"] > 0.05 * STEP_EXAMPLES, counts
