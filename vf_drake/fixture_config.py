"""Fixtures described in YAML: one config type for every fixture, and its builder.

A point, direction or normal may be given in any frame of the scene (``relative_to``),
evaluated at the initial configuration; left empty, a point is the task frame's own initial
position and a MaintainDirection's direction its initial axis, so the fixture starts satisfied
(a line's or a cone's direction and a plane's normal must be given).
"""

import math
from dataclasses import dataclass, field, fields

import numpy as np

from vf_drake.checks import finite_vector
from vf_drake.errors import FixtureError, ModelError, ScenarioError, format_choices
from vf_drake.fixtures import (
    FollowInput,
    Line,
    MaintainDirection,
    MoveAlongLine,
    RotateAroundLine,
    StayAbovePlane,
    StayOnPoint,
)

FIXTURE_TYPES = {
    "StayOnPoint": StayOnPoint,
    "MaintainDirection": MaintainDirection,
    "MoveAlongLine": MoveAlongLine,
    "RotateAroundLine": RotateAroundLine,
    "StayAbovePlane": StayAbovePlane,
    "FollowInput": FollowInput,
}


@dataclass
class FixtureConfig:
    """One fixture of a scenario (SI units unless the key says ``_deg``).

    Attributes:
        type: One of :data:`FIXTURE_TYPES`.
        name: Unique name.
        frame: The task frame it acts on.
        point: VF1's target, VF3's line point, VF5's plane point (m); see the module doc.
        direction: VF2's target direction, VF3's and VF4's line direction.
        normal: VF5's free-side normal.
        relative_to: A frame of the scene in which point/direction/normal are expressed, at
            the initial configuration; empty means the world.
        angle_deg: VF4's angle γ between the frame axis and the line (deg); 90 if empty.
        tolerance: ε (m for positions, rad for angles); empty takes the fixture's default.
        tolerance_deg: ε for angular fixtures (MaintainDirection, RotateAroundLine), in
            degrees (instead of ``tolerance``).
        on_plane_tolerance: VF5's ε₅ (m); empty means the half-space only.
        representation: ``exact`` (if empty) or ``polyhedral``.
        facets: ``[n]`` (n-gon) or ``[n, m]`` (the paper's n×m sphere); empty = default.
        recovery: ``approach`` (if empty) or ``strict``.
        weight: The objective weight, ≤ 10⁶; 1 if empty.
        hold_roll: VF2/VF4: bound the roll about the axis too (the paper's literal form);
            false if empty.
        components: FollowInput: ``all`` (if empty), ``translation`` or ``rotation``.
        correction_speed: m/s or rad/s; empty takes the default.
        capture_distance: How far outside its tolerance the fixture still pulls the frame
            back on its own (m, or rad for angular fixtures); empty takes the default (2 mm,
            5°). Farther out only the user moves it, and the error may not grow.
        approach_time: StayAbovePlane: τ (s) of a damped approach to the plane (0, if empty:
            a hard stop, as the paper's).

    A field the fixture's type reads may be left out, but for the vectors the module doc names;
    one it does not read must be left out (:data:`FIELDS`). Numbers are bounded by 10⁶ (m, s,
    a weight), and angles by 180°.
    """

    type: str = ""
    name: str = ""
    frame: str = ""
    point: list[float] = field(default_factory=list)
    direction: list[float] = field(default_factory=list)
    normal: list[float] = field(default_factory=list)
    relative_to: str = ""
    angle_deg: float | None = None
    tolerance: float | None = None
    tolerance_deg: float | None = None
    on_plane_tolerance: float | None = None
    representation: str = ""
    facets: list[int] = field(default_factory=list)
    recovery: str = ""
    weight: float | None = None
    hold_roll: bool | None = None
    components: str = ""
    correction_speed: float | None = None
    capture_distance: float | None = None
    approach_time: float | None = None


#: The fields each fixture type reads, beyond ``type``, ``name`` and ``frame``: any other
#: field given is refused, so that a key meant for another fixture (an angle on a line,
#: degrees on a distance) is not silently ignored.
_BOUND = ("representation", "facets", "recovery", "weight", "correction_speed", "capture_distance")
FIELDS = {
    "StayOnPoint": ("point", "relative_to", "tolerance", *_BOUND),
    "MaintainDirection": (
        "direction",
        "relative_to",
        "tolerance",
        "tolerance_deg",
        "hold_roll",
        *_BOUND,
    ),
    "MoveAlongLine": ("point", "direction", "relative_to", "tolerance", *_BOUND),
    "RotateAroundLine": (
        "direction",
        "relative_to",
        "angle_deg",
        "tolerance",
        "tolerance_deg",
        "hold_roll",
        *_BOUND,
    ),
    "StayAbovePlane": (
        "point",
        "normal",
        "relative_to",
        "on_plane_tolerance",
        "approach_time",
        "recovery",
        "weight",
        "correction_speed",
        "capture_distance",
    ),
    "FollowInput": ("components", "weight"),
}


def BuildFixture(config: FixtureConfig, context, *, field_name: str):
    """Builds the fixture ``config`` describes, with the task context's initial poses.

    Raises:
        ScenarioError: naming ``field_name`` and what is wrong.
    """

    def fail(message):
        raise ScenarioError(f"field '{field_name}': {message}")

    if config.type not in FIXTURE_TYPES:
        fail(f"type must be {format_choices(FIXTURE_TYPES)}; got {config.type!r}")
    if not config.name:
        fail("a fixture needs a name")
    unused = [
        f.name
        for f in fields(config)
        if f.name not in ("type", "name", "frame", *FIELDS[config.type])
        and _Given(getattr(config, f.name))
    ]
    if unused:
        fail(
            f"{config.type} has no {', '.join(unused)} (its fields: "
            f"{', '.join(FIELDS[config.type])})"
        )
    if config.tolerance is not None and config.tolerance_deg is not None:
        fail("give tolerance (SI) or tolerance_deg, not both")
    for key in ("tolerance_deg", "angle_deg"):  # rad beyond π would name the wrong unit
        value = getattr(config, key)
        if value is not None and not 0.0 <= value <= 180.0:
            fail(f"{key} must be from 0 to 180; got {value:g}")
    frame = context.frame(config.frame, field=f"{field_name}.frame")
    k0 = context.kinematics(frame)
    try:
        X = context.pose(config.relative_to) if config.relative_to else None
    except ModelError as e:
        fail(f"relative_to: {e}")

    def point(default):
        if not config.point:
            return default
        p = _vector(fail, "point", config.point)
        return X @ p if X is not None else p

    def direction(values, name, default):
        if not values:
            return default
        d = _vector(fail, name, values)
        return X.rotation() @ d if X is not None else d

    common = {
        key: getattr(config, key)
        for key in ("weight", "representation", "recovery", "correction_speed", "capture_distance")
        if _Given(getattr(config, key))
    }
    if config.facets:
        common["facets"] = config.facets[0] if len(config.facets) == 1 else tuple(config.facets)
    tolerance = config.tolerance
    if config.tolerance_deg is not None:
        tolerance = math.radians(config.tolerance_deg)
    if tolerance is not None:
        common["tolerance"] = tolerance

    try:
        fixture = _Construct(config, frame, k0, point, direction, common, fail)
    except FixtureError as e:
        fail(str(e))
    return fixture


def _Construct(config, frame, k0, point, direction, common, fail):
    """The fixture of ``config`` on ``frame``; ``point`` and ``direction`` resolve its
    vectors (their defaults from the initial kinematics ``k0``)."""
    kind = config.type
    if kind == "StayOnPoint":
        return StayOnPoint(config.name, frame, point(k0.p_WF), **common)
    hold_roll = {"hold_roll": config.hold_roll} if config.hold_roll is not None else {}
    if kind == "MaintainDirection":
        d = direction(config.direction, "direction", k0.axis_W)
        return MaintainDirection(config.name, frame, d, **hold_roll, **common)
    if kind == "MoveAlongLine":
        d = direction(config.direction, "direction", None)
        if d is None:
            fail("MoveAlongLine needs a direction")
        return MoveAlongLine(config.name, frame, Line(point(k0.p_WF), d), **common)
    if kind == "RotateAroundLine":
        d = direction(config.direction, "direction", None)
        if d is None:
            fail("RotateAroundLine needs a direction")
        angle = math.radians(90.0 if config.angle_deg is None else config.angle_deg)
        return RotateAroundLine(config.name, frame, d, angle=angle, **hold_roll, **common)
    if kind == "StayAbovePlane":
        n = direction(config.normal, "normal", None)
        if n is None:
            fail("StayAbovePlane needs a normal")
        return StayAbovePlane(
            config.name,
            frame,
            point(k0.p_WF),
            n,
            on_plane_tolerance=config.on_plane_tolerance,
            approach_time=config.approach_time or 0.0,
            **common,
        )
    components = {"components": config.components} if config.components else {}
    return FollowInput(config.name, frame, **components, **common)


def _Given(value) -> bool:
    """Whether a field was given in the file: its default is None, "" or []."""
    return value is not None and value != "" and value != []


def _vector(fail, name, values) -> np.ndarray:
    try:
        return finite_vector(values, name)
    except FixtureError as e:
        fail(str(e))
