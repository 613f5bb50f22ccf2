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
