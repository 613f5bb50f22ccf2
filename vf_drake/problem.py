"""VirtualFixtureProblem: one control tick without a Diagram — kinematics, fixtures, program.

The pure problem object behind :class:`~vf_drake.controller.VirtualFixtureController` (in the
spirit of mink's ``solve_ik``): tests, notebooks and hardware bridges can build it from a
MultibodyPlant and call :meth:`VirtualFixtureProblem.Solve` with a configuration and a user
input.

A task may have several **phases** (the substeps of suturing), each with its own fixtures and
the goals that end it; a single list of fixtures is one phase.
"""

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from numbers import Real

import numpy as np

from vf_drake.checks import MAX_PERIOD, MIN_PERIOD, finite_positive, real_array, sum_is_finite
from vf_drake.errors import FixtureError, format_choices
from vf_drake.fixtures.base import Fixture
from vf_drake.fixtures.joint_limits import JointLimits
from vf_drake.geometry import cross3
from vf_drake.kinematics import (
    FrameKinematics,
    TaskFrame,
    TaskFrameEvaluator,
    check_one_dof_joints,
    checked_positions,
)
from vf_drake.program import FixtureProgram
from vf_drake.safety import SafetyLimits, Status, TickReport

_log = logging.getLogger("vf_drake")

#: The parts of the user's input [ω; v], in order, and how a warning names each.
INPUT_PARTS = {"rotation": "rotation about x, y, z", "translation": "translation along x, y, z"}


@dataclass
class Goal:
    """A phase's goal: reached when ``|measure.error(·)| ≤ threshold``.

    Attributes:
        measure: A fixture used as a measure (it need not be in the phase's program), e.g. a
            :class:`~vf_drake.fixtures.stay_on_point.StayOnPoint` at the entry point.
        threshold: The error below which the goal is reached (m or rad).
    """

    measure: Fixture
    threshold: float

    def __post_init__(self):
        if not isinstance(self.measure, Fixture):
            got = type(self.measure).__name__
            raise FixtureError(f"a goal's measure must be a Fixture; got a {got}")
        threshold = self.threshold
        if isinstance(threshold, bool) or not isinstance(threshold, Real):
            threshold = math.nan  # a string, None: refused below
        if not (math.isfinite(threshold) and threshold >= 0):
            raise FixtureError(
                f"goal '{self.measure.name}': threshold must be finite and ≥ 0; got "
                f"{self.threshold!r}"
            )


@dataclass
class Phase:
    """A set of fixtures active together, and the goals that complete it.

    Attributes:
        name: e.g. ``"align_tip"``.
        fixtures: The fixtures whose rows and bounds make the phase's program.
        goals: When every goal is reached the sequencer may move to the next phase.
    """

    name: str
    fixtures: Sequence[Fixture]
    goals: Sequence[Goal] = field(default_factory=tuple)

    def __post_init__(self):
        self.fixtures = _listed(self.fixtures, Fixture, f"phase '{self.name}': fixtures")
        self.goals = _listed(self.goals, Goal, f"phase '{self.name}': goals")


@dataclass
class TickContext:
    """What a fixture that looks beyond its own frame may read during a tick.

    Attributes:
        plant: The controller's plant.
        plant_context: Its context, at this tick's measured q.
    """

    plant: object
    plant_context: object

    def query_object(self):
        """SceneGraph's QueryObject at this tick's q (geometry queries: signed distances)."""
        return self.plant.get_geometry_query_input_port().Eval(self.plant_context)


@dataclass
class TickResult:
    """The outcome of one tick.

    Attributes:
        report: Status, step Δq, residual and reason (:class:`~vf_drake.safety.TickReport`).
        fixture_errors: Each fixture's signed error (SI), shape (F,) over all phases' fixtures
            in :attr:`VirtualFixtureProblem.fixtures` order; NaN for fixtures not in the phase.
        goal_errors: The phase's goal errors (SI), shape (G_max,), padded with 0.
        kinematics: The task frames' kinematics this tick, by frame name.
    """

    report: TickReport
    fixture_errors: np.ndarray
    goal_errors: np.ndarray
    kinematics: dict


class VirtualFixtureProblem:
    """The per-tick virtual-fixture problem for one robot.

    Args:
        plant: A finalized MultibodyPlant of the controlled robot (and tool); all its joints
            are controlled, and q̇ = v for each (revolute, prismatic, planar, universal or screw
            joints; a ball, RPY or free joint is refused, naming it). It is only read; the
            problem owns its context.
        fixtures: The fixtures of a single-phase task. Give either this or ``phases``. Their
            task frames, and the command frame, must be on bodies a joint moves (one fixed to
            the world is refused: its every tick would hold as near-singular).
        phases: The phases of a multi-step task. A part of the input (its rotation or its
            translation) that no fixture's objective follows in any phase
            (:attr:`unfollowed_input`) is logged as a warning here, once: the tool would not
            move along it. A FollowInput says which parts the hand moves: with one, the parts
            it leaves out are not warned of.
        joint_limits: Defaults to the plant's position and velocity limits.
        command_frame: The task frame whose spatial velocity the user's input commands (a
            :class:`~vf_drake.kinematics.TaskFrame`); defaults to the first fixture's frame.
            Task frames on its body, or on a body welded to it, are given the same rigid
            motion (v_F = v_C + ω × p_CF). A frame on any other body (a second robot's tool,
            or a link a joint moves relative to the command frame) is not commanded by the
            input: its desired twist is zero, so its fixtures still bound and correct it, and
            their free directions (a FollowInput on it, a plane's tangent directions, a roll)
            hold it still.
        solver, solver_options, safety, unconstrained_first: See
            :class:`~vf_drake.program.FixtureProgram`.
        diagram: A built Diagram holding ``plant`` and the SceneGraph it is registered with
            (as :func:`pydrake.multibody.plant.AddMultibodyPlantSceneGraph` makes). Needed by
            fixtures that query geometry (``uses_geometry``); the problem owns a context of it.
    """

    def __init__(
        self,
        plant,
        fixtures: Sequence[Fixture] | None = None,
        *,
        phases: Sequence[Phase] | None = None,
        joint_limits: JointLimits | None = None,
        command_frame: TaskFrame | None = None,
        solver: str = "clarabel",
        solver_options: dict | None = None,
        safety: SafetyLimits | None = None,
        unconstrained_first: bool = True,
        diagram=None,
    ):
        if (fixtures is None) == (phases is None):
            raise FixtureError("give either fixtures or phases, not both and not neither")
        if phases is None:
            phases = [Phase("main", _listed(fixtures, Fixture, "fixtures"))]
        phases = _listed(phases, Phase, "phases")
        if not phases or not all(p.fixtures for p in phases):
            raise FixtureError("every phase needs at least one fixture")
        check_one_dof_joints(plant)
        self.plant = plant
        self.phases = list(phases)
        self.safety = safety or SafetyLimits()
        self.joint_limits = joint_limits or JointLimits.FromPlant(plant)
        if self.joint_limits.num_joints != plant.num_positions():
            raise FixtureError(
                f"joint limits cover {self.joint_limits.num_joints} joints but the plant has "
                f"{plant.num_positions()}"
            )
        self.fixtures = _unique_fixtures(self.phases)
        self._fixture_index = {f.name: i for i, f in enumerate(self.fixtures)}
        if command_frame is not None and not isinstance(command_frame, TaskFrame):
            raise FixtureError(
                f"command_frame must be a TaskFrame; got a {type(command_frame).__name__}"
            )
        self.command_frame = command_frame or self.phases[0].fixtures[0].frame
        frames = [self.command_frame]
        for p in self.phases:
            frames += [f.frame for f in p.fixtures] + [g.measure.frame for g in p.goals]
        self._evaluators = {}
        for frame in frames:
            known = self._evaluators.get(frame.name)
            if known is not None and known.task_frame != frame:
                raise FixtureError(f"two different task frames are both named '{frame.name}'")
            if known is None:
                self._evaluators[frame.name] = TaskFrameEvaluator(plant, frame)
        # A frame no joint moves has a zero Jacobian: every tick would hold, near-singular. A
        # fixture that queries geometry builds its rows from that, not from its frame.
        moved = [self.command_frame] + [
            f.frame for p in self.phases for f in p.fixtures if not f.uses_geometry
        ]
        for frame in moved:
            if plant.IsAnchored(self._evaluators[frame.name].body):
                raise FixtureError(
                    f"task frame '{frame.name}' (on '{frame.parent_frame}') is not moved by any "
                    "joint of the plant: it is fixed to the world; a task frame must be on the "
                    "robot's moving links or the tool"
                )
        self.programs = [
            FixtureProgram(
                p.fixtures,
                self.joint_limits,
                solver=solver,
                solver_options=solver_options,
                safety=self.safety,
                unconstrained_first=unconstrained_first,
            )
            for p in self.phases
        ]
        self._phase_frames = [
            sorted(
                {self.command_frame.name}
                | {f.frame.name for f in p.fixtures}
                | {g.measure.frame.name for g in p.goals}
            )
            for p in self.phases
        ]
        self._phase_columns = [
            np.array([self._fixture_index[f.name] for f in p.fixtures]) for p in self.phases
        ]
        self.max_goals = max(len(p.goals) for p in self.phases)
        if diagram is not None:
            self._root_context = diagram.CreateDefaultContext()
            self._context = plant.GetMyMutableContextFromRoot(self._root_context)
        else:
            self._root_context = None
            self._context = plant.CreateDefaultContext()
        needing = [f.name for f in self.fixtures if f.uses_geometry]
        if needing and diagram is None:
            raise FixtureError(
                f"fixtures {needing} query geometry: give the problem the Diagram that holds "
                "the plant and its SceneGraph (diagram=...)"
            )
        self._tick = TickContext(plant, self._context)
        self._phase_evaluators = [
            [(name, self._evaluators[name]) for name in names] for names in self._phase_frames
        ]
        # Which task frames move rigidly with the command frame: only those follow the input.
        rigid = plant.GetBodiesWeldedTo(self._evaluators[self.command_frame.name].body)
        rigid = {b.index() for b in rigid}
        self._phase_fixtures = [
            [
                (f, f.frame.name, self._evaluators[f.frame.name].body.index() in rigid)
                for f in p.fixtures
            ]
            for p in self.phases
        ]
        #: The parts of the input ("rotation", "translation") no phase's objective follows.
        self.unfollowed_input = unfollowed_input(self._phase_fixtures)
        if not _input_chosen(self._phase_fixtures):
            _WarnIfUnfollowed(self.unfollowed_input, self.command_frame.name)
        # A goal whose measure is one of its phase's fixtures reads the error from that
        # fixture's rows instead of computing them again (suturing's align substeps).
        self._phase_goals = [
            [(g.measure, _index_of(g.measure, p.fixtures)) for g in p.goals] for p in self.phases
        ]
        self._no_errors = np.full(len(self.fixtures), np.nan)
        self._no_goals = np.zeros(self.max_goals)
        self._zero6 = np.zeros(6)
        self._n = plant.num_positions()

    @property
    def num_joints(self) -> int:
        return self.plant.num_positions()

    def Solve(
        self,
        q: np.ndarray,
        V_user: np.ndarray,
        period: float,
        *,
        phase: int = 0,
        relax: bool = False,
        input_valid: bool = True,
    ) -> TickResult:
        """Solves one tick at configuration q for the user's input.

        Args:
            q: Measured joint positions (rad or m), shape (n,).
            V_user: Desired spatial velocity of the command frame, [ω; v] in world
                (rad/s, m/s), shape (6,).
            period: Control period h (s), from 1e-5 to 1.
            phase: Index of the active phase, an int; one out of range holds the robot
                (``INPUT_INVALID``: a sequencer's phase it does not have).
            relax: The user's explicit relax action: tolerances × ``safety.relax_scale``.
            input_valid: False holds the robot (stale, invalid or paused input).

        Returns:
            The :class:`TickResult`; ``report.dq`` is the step to command (zero on a hold).

        Raises:
            FixtureError: q, V_user, the period or the phase is malformed (a shape, a type): a
                caller's error, not the robot's. Non-finite values are not: they hold, as
                ``NON_FINITE``.
        """
        _check_phase_type(phase)
        # Flags are bools: a truthy 0.3 or "False" had relaxed the tolerances or moved the robot.
        if not (isinstance(relax, _BOOLS) and isinstance(input_valid, _BOOLS)):
            for which, value in (("relax", relax), ("input_valid", input_valid)):
                if not isinstance(value, _BOOLS):
                    raise FixtureError(f"{which} must be True or False; got {value!r}")
        try:
            V_user = real_array(V_user)
        except (TypeError, ValueError):
            raise FixtureError(f"V_user must be 6 real numbers, [ω; v]; got {V_user!r}") from None
        if V_user.shape != (6,):
            raise FixtureError(f"V_user must be [ω; v], shape (6,); got {V_user.shape}")
        if not 0 <= phase < len(self.phases):
            message = f"phase {phase} is not in 0..{len(self.phases) - 1}"
            return self._Held(Status.INPUT_INVALID, message)
        q = checked_positions(q, self._n)
        try:
            period_ok = MIN_PERIOD <= period <= MAX_PERIOD and not isinstance(period, bool)
        except TypeError:  # not a number: the check below says so
            period_ok = False
        if not period_ok:
            period = finite_positive(period, "the period", "s")
            raise FixtureError(
                f"the period must be from {MIN_PERIOD:g} to {MAX_PERIOD:g} s; got {period:g}"
            )
        # The sum is the fast test; finite entries whose sum overflows (1e308 twice) are out of
        # range, or, on joints without limits, too large to compute with.
        q_sum_finite = sum_is_finite(q)
        if not (q_sum_finite or np.all(np.isfinite(q))):
            return self._Held(
                Status.NON_FINITE,
                "the measured joint positions are not finite",
            )
        overrun = self.joint_limits.overrun(q, self.safety.max_limit_overrun)
        if overrun is not None:
            return self._Held(Status.STATE_OUT_OF_RANGE, f"{overrun}: an encoder fault")
        if not q_sum_finite:
            return self._Held(
                Status.NON_FINITE,
                "the measured joint positions are too large to compute with (their sum "
                "overflows): an encoder fault",
            )
        kinematics = self._kinematics(q, phase)
        # Six Python floats: cheaper to test and to take norms of than a small array.
        user = V_user.tolist()
        # The sum is the fast test; finite entries whose sum overflows (1e308) are finite, and
        # the range check below refuses them as out of range rather than "not finite".
        user_ok = math.isfinite(sum(user)) or all(map(math.isfinite, user))
        V = V_user if user_ok else self._zero6
        turning = user_ok and any(user[:3])
        rows = self._rows(phase, kinematics, V, turning, period)
        errors, goals = self._errors(phase, rows, kinematics)

        report = self._input_check(user, user_ok, input_valid)
        if report is None:
            scale = self.safety.relax_scale if relax else 1.0
            report = self.programs[phase].Solve(rows, q, period, tolerance_scale=scale)
        return TickResult(report, errors, goals, kinematics)

    def Errors(self, q: np.ndarray, *, phase: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """The errors a tick at q would report, without solving for a step.

        Args:
            q: Joint positions (rad or m), shape (n,).
            phase: Index of the active phase.

        Returns:
            ``(fixture_errors, goal_errors)``, shapes (F,) and (G,) as in :class:`TickResult`;
            NaN where a fixture is not in ``phase``, and everywhere if q is not finite or the
            phase does not exist.

        Raises:
            FixtureError: q or the phase is malformed (a shape, a type).
        """
        _check_phase_type(phase)
        q = checked_positions(q, self._n)
        if not (0 <= phase < len(self.phases) and sum_is_finite(q)):
            return self._no_errors.copy(), np.full_like(self._no_goals, math.nan)
        kinematics = self._kinematics(q, phase)
        # A fixture's error is a function of the kinematics alone, whatever the input and period.
        rows = self._rows(phase, kinematics, self._zero6, False, 1.0)
        return self._errors(phase, rows, kinematics)

    def _kinematics(self, q, phase) -> dict:
        """Each of ``phase``'s task frames' :class:`FrameKinematics` at q, by name."""
        self.plant.SetPositions(self._context, q)
        return {name: ev.Calc(self._context) for name, ev in self._phase_evaluators[phase]}

    def _rows(self, phase, kinematics, V, turning: bool, period) -> list:
        """Each fixture of ``phase``'s :class:`FixtureRows`, for the command frame's twist V
        (zero for frames not rigidly attached to the command frame)."""
        command = self.command_frame.name
        p_WC = kinematics[command].p_WF
        shifted = {}
        rows = []
        for fixture, frame, rigid in self._phase_fixtures[phase]:
            kin = kinematics[frame]
            V_F = shifted.get(frame)
            if V_F is None:
                V_F = V if rigid else self._zero6
                if turning and rigid and frame != command:
                    # The same rigid motion seen at this frame: v_F = v_C + ω × p_CF.
                    V_F = V.copy()
                    V_F[3:] += cross3(V[:3], kin.p_WF - p_WC)
                shifted[frame] = V_F
            if fixture.uses_geometry:
                fixture.Prepare(self._tick)
            rows.append(fixture.compute_rows(kin, V_F, period))
        return rows

    def _errors(self, phase, rows, kinematics) -> tuple[np.ndarray, np.ndarray]:
        """(fixture errors, goal errors) from ``phase``'s rows."""
        errors = self._no_errors.copy()
        errors[self._phase_columns[phase]] = [r.error for r in rows]
        goals = self._no_goals.copy()
        for i, (measure, row) in enumerate(self._phase_goals[phase]):
            if row is None:
                goals[i] = measure.error(kinematics[measure.frame.name])
            else:
                goals[i] = rows[row].error
        return errors, goals

    def _Held(self, status: Status, message: str) -> TickResult:
        report = TickReport(status, (), message, self._zero_step())
        return TickResult(report, self._no_errors.copy(), self._no_goals.copy(), {})

    def _input_check(self, user: list, user_ok, input_valid) -> TickReport | None:
        if not input_valid:
            return TickReport(
                Status.INPUT_INVALID, (), "the user input is invalid or stale", self._zero_step()
            )
        if not user_ok:
            return TickReport(
                Status.NON_FINITE, (), "the user input is not finite", self._zero_step()
            )
        angular = math.hypot(*user[:3])
        speed = math.hypot(*user[3:])
        if speed > self.safety.max_input_speed or angular > self.safety.max_input_angular_speed:
            return TickReport(
                Status.INPUT_OUT_OF_RANGE,
                (),
                f"the user input asks for {speed:.3g} m/s and {angular:.3g} rad/s; limits are "
                f"{self.safety.max_input_speed:g} m/s and "
                f"{self.safety.max_input_angular_speed:g} rad/s",
                self._zero_step(),
            )
        return None

    def _zero_step(self) -> np.ndarray:
        return np.zeros(self.num_joints)

    def FrameKinematics(self, q: np.ndarray, frame_name: str) -> FrameKinematics:
        """Returns the named task frame's kinematics at q (for metrics and visualization).

        Args:
            q: Joint positions (rad or m), shape (n,).
            frame_name: The name of one of the problem's task frames (a fixture's, a goal's
                or the command frame), not of a plant frame.

        Raises:
            FixtureError: No task frame of the problem has that name (the names are listed),
                or q is malformed.
        """
        evaluator = self._evaluators.get(frame_name)
        if evaluator is None:
            raise FixtureError(
                f"no task frame named {frame_name!r} in the problem; valid choices: "
                f"{format_choices(sorted(self._evaluators))}"
            )
        self.plant.SetPositions(self._context, checked_positions(q, self._n))
        return evaluator.Calc(self._context)

    def fixture_names(self) -> list[str]:
        return [f.name for f in self.fixtures]

    def Reset(self) -> None:
        """Forgets what the fixtures track from tick to tick (:meth:`Fixture.Reset`) and the
        programs' backoffs (:meth:`~vf_drake.program.FixtureProgram.Reset`), for a new run
        from the start: a path's closest point, tracked to its end by the last run, would
        otherwise start there, and a backoff would skip the next run's first tries."""
        for fixture in self.fixtures:
            fixture.Reset()
        for program in self.programs:
            program.Reset()


#: The types a flag argument may have (numpy's bool too).
_BOOLS = (bool, np.bool_)


def unfollowed_input(phase_fixtures) -> tuple[str, ...]:
    """The parts of the user's input that no objective row follows in any phase.

    A part (``"rotation"``: ω, ``"translation"``: v, of the command frame's twist [ω; v]) is
    followed when some fixture of some phase, on a frame rigid with the command frame,
    declares it (:meth:`~vf_drake.fixtures.base.Fixture.followed_input`: it follows the part,
    or holds it on purpose); the input along a part no one declares moves no objective
    target, so the tool does not move along it.
    A phase that drops a part on purpose (a hold at the end of a path, its orientation held
    by two points) is no fault while another phase follows it: only a part dropped in every
    phase is returned.

    Args:
        phase_fixtures: For each phase, its ``(fixture, frame name, rigid)`` triples, as
            :class:`VirtualFixtureProblem` keeps them.

    Returns:
        The unfollowed parts, in :data:`INPUT_PARTS` order; ``()`` when every part is followed.
    """
    followed = {
        part
        for phase in phase_fixtures
        for fixture, _, rigid in phase
        if rigid
        for part in fixture.followed_input()
    }
    return tuple(part for part in INPUT_PARTS if part not in followed)


def _input_chosen(phase_fixtures) -> bool:
    """Whether some phase has a fixture, on a frame rigid with the command frame, whose
    followed parts of the input are the user's choice (:attr:`Fixture.chooses_input`: a
    FollowInput): the parts it leaves out are then left on purpose, and not warned of.
    ``phase_fixtures`` as for :func:`unfollowed_input`."""
    return any(
        fixture.chooses_input for phase in phase_fixtures for fixture, _, rigid in phase if rigid
    )


def _WarnIfUnfollowed(parts: Sequence[str], command_frame: str) -> None:
    """Logs a warning naming the input's ``parts`` (from :func:`unfollowed_input`) that the
    tool will not follow, and the FollowInput fixture on ``command_frame`` that would."""
    if not parts:
        return
    named = " and ".join(INPUT_PARTS[p] for p in parts)
    components = parts[0] if len(parts) == 1 else "all"
    one = len(parts) == 1
    _log.warning(
        "the input's %s %s no fixture's objective: the tool will not follow %s; add a "
        "FollowInput fixture on '%s' (components: %s)",
        named,
        "moves" if one else "move",
        "it" if one else "them",
        command_frame,
        components,
    )


def _check_phase_type(phase) -> None:
    """Raises FixtureError unless ``phase`` is an int (numpy's too, not a bool)."""
    if not isinstance(phase, (int, np.integer)) or isinstance(phase, bool):
        raise FixtureError(f"phase must be an int; got {phase!r}")


def _index_of(fixture, fixtures) -> int | None:
    """The position of ``fixture`` itself (not an equal one) in ``fixtures``, or None."""
    return next((i for i, f in enumerate(fixtures) if f is fixture), None)


def _listed(items, kind: type, what: str) -> list:
    """``items`` as a list, if it is an iterable of ``kind``; else a FixtureError naming ``what``
    (a lone fixture, or a string, would otherwise fail later with an unnamed TypeError)."""
    if isinstance(items, (str, bytes, kind)) or not isinstance(items, Iterable):
        got = type(items).__name__
        raise FixtureError(f"{what} must be a list of {kind.__name__}s; got {got}")
    items = list(items)
    wrong = [type(i).__name__ for i in items if not isinstance(i, kind)]
    if wrong:
        raise FixtureError(f"{what} must be {kind.__name__}s; got a {wrong[0]}")
    return items


def _unique_fixtures(phases) -> list[Fixture]:
    """All fixtures of all phases, each once, in order; a name must mean one object."""
    seen = {}
    for p in phases:
        for f in p.fixtures:
            other = seen.get(f.name)
            if other is not None and other is not f:
                raise FixtureError(f"two different fixtures are both named '{f.name}'")
            seen[f.name] = f
    return list(seen.values())
