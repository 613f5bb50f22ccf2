"""Status codes and the thresholds of the hold-or-command decision (§22.2.2).

A tick commands motion only when its status is :attr:`Status.OK` or :attr:`Status.RELAXED`;
every other status holds the robot still (Δq = 0) and names its reason and the fixtures
involved. Constraints are relaxed only while the user explicitly asks (the ``relax`` input).
"""

import enum
from dataclasses import dataclass, field

import numpy as np

from vf_drake.checks import non_negative, positive
from vf_drake.errors import FixtureError


class Status(enum.IntEnum):
    """Why a tick moved or held. The value is what the ``status`` port carries."""

    OK = 0
    #: Commanding motion with tolerances widened by the user's explicit relax action.
    RELAXED = 1
    #: The user input was flagged invalid or stale (or paused); the robot holds.
    INPUT_INVALID = 2
    #: A robot state, user input, fixture target or Jacobian entry was NaN or infinite.
    NON_FINITE = 3
    #: The user input asked for more than ``max_input_speed`` / ``max_input_angular_speed``.
    INPUT_OUT_OF_RANGE = 4
    #: No Δq satisfies every bound (e.g. a strict fixture that one step cannot get back into).
    INFEASIBLE = 5
    #: The solver failed for another reason (iteration limit, numerical trouble, exception).
    SOLVER_FAILED = 6
    #: A bounded direction of some fixture has lost rank: the robot is near a singularity.
    NEAR_SINGULAR = 7
    #: The returned Δq is not finite or leaves the joint step box: an "extremely large" solution.
    SOLUTION_TOO_LARGE = 8
    #: The solver's Δq violates a fixture bound by more than ``bound_tolerance``.
    BOUND_VIOLATED = 9
    #: The objective residual is larger than standing still would give: no appropriate solution.
    RESIDUAL_TOO_LARGE = 10
    #: The tick came more than ``late_tick_factor`` periods after the last one (loop overrun).
    LATE_TICK = 11
    #: A joint's reading moved faster than ``max_joint_jump_factor`` × its rate limit since the
    #: last tick (an encoder spike); the robot holds where it was last sent, not at the reading.
    STATE_JUMP = 12
    #: A joint's reading lies beyond its position limits by more than ``max_limit_overrun`` of
    #: its range: no robot gets there, so the encoder is faulty; the robot holds where it was
    #: last sent, and no step is taken from the reading.
    STATE_OUT_OF_RANGE = 13
    #: The robot lies farther outside a fixture's tolerance than its capture distance, after
    #: it had been within it: it did not follow the command (a servo that cannot hold it, a
    #: push); the robot holds where it is (:mod:`vf_drake.capture_watch`).
    FIXTURE_LOST = 14

    @property
    def reason(self) -> str:
        """The snake_case reason, e.g. ``"near_singular"``."""
        return self.name.lower()

    @property
    def moves(self) -> bool:
        """True if a tick with this status commands motion."""
        return self in (Status.OK, Status.RELAXED)


@dataclass
class SafetyLimits:
    """Thresholds of the safety checks. Defaults suit a surgical robot moving ≲ 10 mm/s.

    Attributes:
        max_input_speed: Largest user translational speed accepted (m/s). 0.1 by default.
        max_input_angular_speed: Largest user angular speed accepted (rad/s). 2.0 by default.
        min_singular_value: Smallest singular value allowed for any fixture's bounded rows
            C = ∂e/∂Δq (m/rad, m/m or rad/rad); below it the tick holds as near-singular.
            1e-3 by default.
        bound_tolerance: How far the solver's step may violate a bound (m or rad) before the
            tick holds. 1e-6 by default: the bounds hold to a micrometre.
        max_residual_ratio: Hold if the objective residual exceeds this multiple of the residual
            of standing still, ‖M Δq − t‖ > ratio · ‖t‖ (+ 1e-9). Δq = 0 is always a candidate,
            so an optimal step has ratio ≤ 1; more means the solution is wrong. 1.0 by default.
        relax_scale: The factor on every fixture's tolerance (not a speed cap's:
            ``Fixture.relaxes``) while the user holds the relax
            action. 10 by default.
        late_tick_factor: A tick later than this many control periods after the previous one
            holds (the loop overran). 1.5 by default.
        max_joint_jump_factor: Hold if a joint's measured position changed by more than this
            multiple of its rate limit × the time since the previous tick: no joint moves that
            fast, so the reading is a spike. 3 by default; 0 disables the check (e.g. for
            encoder noise larger than q̇_max h). After a jump the readings stay distrusted
            until one agrees with where the robot was sent (within the controller's
            ``resync_steps``): a spike that persists is never stepped from.
        max_limit_overrun: Hold if a joint reads beyond its position limits by more than this
            fraction of its range (upper − lower; a joint without finite limits is not
            checked): a dynamic plant overshoots a limit by a little, while a reading of 10 m
            on a 0.4 m stage is an encoder fault, and a step from it would command the robot
            there. 0.1 by default.
    """

    max_input_speed: float = 0.1
    max_input_angular_speed: float = 2.0
    min_singular_value: float = 1e-3
    bound_tolerance: float = 1e-6
    max_residual_ratio: float = 1.0
    relax_scale: float = 10.0
    late_tick_factor: float = 1.5
    max_joint_jump_factor: float = 3.0
    max_limit_overrun: float = 0.1

    def __post_init__(self):
        def fail(name, message):
            raise FixtureError(f"safety limits: {name} {message}")

        self.check(fail)

    def check(self, fail, prefix: str = "") -> None:
        """Calls ``fail(field, message)`` on the first value out of range."""
        for name in (
            "max_input_speed",
            "max_input_angular_speed",
            "bound_tolerance",
            "max_residual_ratio",
            "relax_scale",
            "late_tick_factor",
            "max_limit_overrun",
        ):
            positive(fail, prefix + name, getattr(self, name))
        non_negative(fail, prefix + "min_singular_value", self.min_singular_value)
        non_negative(fail, prefix + "max_joint_jump_factor", self.max_joint_jump_factor)


@dataclass(frozen=True)
class TickReport:
    """What one tick decided and why. Immutable: a report is shared, never copied.

    Attributes:
        status: The tick's :class:`Status`.
        fixtures: Names of the fixtures involved in a hold (empty if none or not applicable).
        message: A one-line human-readable explanation.
        dq: The step commanded (zeros on a hold), shape (n,).
        residual: The objective residual ‖M Δq − t‖ over all fixtures (m or rad per tick).
        solve_time_us: Wall time of computing the step (µs): the unconstrained minimiser's
            linear solve, and the solver call when one was made; 0 if neither ran.
        solver_called: True if the Drake solver ran this tick; False when the objective's own
            minimiser or the active-set step answered (or the tick held before solving).
        bound_active: True if the step is not the objective's own minimiser: a bound or the
            joint box binds (the active-set step answered), or the solver ran (while one binds,
            or in the backoff after one did).
    """

    status: Status
    fixtures: tuple = ()
    message: str = ""
    dq: np.ndarray = field(default_factory=lambda: np.zeros(0))
    residual: float = 0.0
    solve_time_us: float = 0.0
    solver_called: bool = False
    bound_active: bool = False

    def __post_init__(self):
        self.dq.flags.writeable = False

    def __deepcopy__(self, memo):
        # Drake copies abstract state by deepcopy each tick; an immutable report can be shared.
        return self

    @property
    def moves(self) -> bool:
        return self.status.moves


class FirstReports:
    """The first and the last report of each status other than OK in a run, and when they came
    (immutable).

    What a summary of a run needs to say *why* it held, not only how often: the reason's first
    tick, the fixtures involved and the message (e.g. which bounds conflict), and its last
    (a brief early fault must not hide a later one of the same status).

    Attributes:
        entries: ``((status, t (s), report), ...)``, the first of each status, in the order
            the statuses first came.
        lasts: The same for the last report of each status, in the same order.
    """

    __slots__ = ("_index", "entries", "lasts")

    def __init__(self, entries: tuple = (), lasts: tuple | None = None):
        self.entries = tuple(entries)
        self.lasts = self.entries if lasts is None else tuple(lasts)
        self._index = {status: i for i, (status, _, _) in enumerate(self.entries)}

    def __contains__(self, status: Status) -> bool:
        return status in self._index

    def With(self, status: Status, t: float, report: TickReport) -> "FirstReports":
        """These reports and ``report``, of ``status``, at time t (s): its first, or its last
        so far."""
        entry = (status, float(t), report)
        i = self._index.get(status)
        if i is None:
            return FirstReports((*self.entries, entry), (*self.lasts, entry))
        return FirstReports(self.entries, (*self.lasts[:i], entry, *self.lasts[i + 1 :]))

    def AsDicts(self) -> list[dict]:
        """``[{"reason", "t", "fixtures", "message", "last": {"t", "fixtures", "message"}}]``,
        for a log's metadata (JSON)."""
        return [
            {**_AsDict(r, t), "reason": s.reason, "last": _AsDict(last, last_t)}
            for (s, t, r), (_, last_t, last) in zip(self.entries, self.lasts, strict=True)
        ]

    def __deepcopy__(self, memo):
        # Drake copies abstract state by deepcopy each tick; an immutable record can be shared.
        return self


def _AsDict(report: TickReport, t: float) -> dict:
    return {"t": t, "fixtures": list(report.fixtures), "message": report.message}
