"""Range checks for configuration values; each calls ``fail(field, message)`` when one fails.

``fail`` raises (see :func:`vf_drake.scenario.CheckScenario`), so a check never returns on a
bad value.
"""

import math


def positive(fail, name: str, value, upper: float | None = None) -> None:
    """A finite number > 0 (and ≤ upper, if given)."""
    if isinstance(value, bool) or not (
        isinstance(value, (int, float)) and math.isfinite(value) and value > 0
    ):
        fail(name, f"must be a finite number > 0; got {value!r}")
    if upper is not None and value > upper:
        fail(name, f"must be ≤ {upper:g}; got {value!r}")


def non_negative(fail, name: str, value, upper: float | None = None) -> None:
    """A finite number ≥ 0 (and ≤ upper, if given)."""
    if isinstance(value, bool) or not (
        isinstance(value, (int, float)) and math.isfinite(value) and value >= 0
    ):
        fail(name, f"must be a finite number ≥ 0; got {value!r}")
    if upper is not None and value > upper:
        fail(name, f"must be ≤ {upper:g}; got {value!r}")


def vector(fail, name: str, value, size: int = 3, *, nonzero: bool = False) -> None:
    """A list of ``size`` finite numbers (not all zero, if ``nonzero``)."""
    if len(value) != size or not all(
        isinstance(v, (int, float)) and math.isfinite(v) for v in value
    ):
        fail(name, f"must be {size} finite numbers; got {value!r}")
    if nonzero and math.hypot(*value) < 1e-12:
        fail(name, "must not be the zero vector")


def choice(fail, name: str, value, choices) -> None:
    """One of ``choices``."""
    from vf_drake.errors import format_choices

    if value not in choices:
        fail(name, f"must be {format_choices(choices)}; got {value!r}")


def integer(fail, name: str, value, lower: int, upper: int) -> None:
    """An integer in [lower, upper]."""
    if isinstance(value, bool) or not isinstance(value, int) or not lower <= value <= upper:
        fail(name, f"must be an integer from {lower} to {upper}; got {value!r}")


def task_frame(fail, name: str, value, frame_names) -> None:
    """The name of one of the scenario's task frames."""
    from vf_drake.errors import format_choices

    if value not in frame_names:
        valid = format_choices(sorted(frame_names)) or "(none: add task_frames)"
        fail(name, f"no task frame '{value}'; valid choices: {valid}")
