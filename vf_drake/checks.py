"""Range checks for configuration values; each calls ``fail(field, message)`` when one fails.

``fail`` raises (see :func:`vf_drake.scenario.CheckScenario`), so a check never returns on a
bad value. :func:`finite_positive` is the one for a constructor's or a call's own argument.
"""

import math
from numbers import Real

import numpy as np


def finite_positive(value, what: str, unit: str = "", *, error=None) -> float:
    """``value`` as a float if it is a finite number > 0 (numpy's scalars included).

    Args:
        value: The argument.
        what: Its name in the message, e.g. ``"control_period"``.
        unit: Its unit, e.g. ``"s"``, for the message.
        error: The exception type to raise; :class:`~vf_drake.errors.FixtureError` by default.

    Raises:
        error: ``"{what} must be finite and > 0 {unit}; got {value}"`` — for NaN, ±inf, ≤ 0,
            and for what is not a number at all (a string, None, a bool), which would otherwise
            fail later with a TypeError that names nothing.
    """
    if isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value):
        if value > 0:
            return float(value)
    if error is None:
        from vf_drake.errors import FixtureError

        error = FixtureError
    unit = f" {unit}" if unit else ""
    shown = value if isinstance(value, Real) else repr(value)  # np.float64(nan) reads "nan"
    raise error(f"{what} must be finite and > 0{unit}; got {shown}")


#: The largest magnitude of a configured number (m, s, Hz, a gain, a vector's component) where
#: its check names no bound of its own: a finite 1e308 passes every finiteness check, then
#: overflows (a norm, a phase 2π f t) or makes a math domain error.
MAX_SETTING = 1e6


#: The shortest period a configuration may give a periodic event (s), 100 kHz: a tiny one
#: (1e-300 s) passes as > 0, then steps without end.
MIN_PERIOD = 1e-5

#: The longest control period (s): each step is linearised at its start, and a step of more
#: than a second is not a fixture (a 0.5 s period let one step leave a pivot 33–43 mm out).
MAX_PERIOD = 1.0


def positive(fail, name: str, value, upper: float = MAX_SETTING, *, least: float = 0.0) -> None:
    """A finite number > 0, ≥ ``least`` and ≤ upper (by default :data:`MAX_SETTING`)."""
    if isinstance(value, bool) or not (
        isinstance(value, (int, float)) and math.isfinite(value) and value > 0
    ):
        fail(name, f"must be a finite number > 0; got {value!r}")
    if value > upper:
        fail(name, f"must be ≤ {upper:g}; got {value!r}")
    if value < least:
        fail(name, f"must be ≥ {least:g}; got {value!r}")


def non_negative(fail, name: str, value, upper: float = MAX_SETTING) -> None:
    """A finite number ≥ 0 and ≤ upper (by default :data:`MAX_SETTING`)."""
    if isinstance(value, bool) or not (
        isinstance(value, (int, float)) and math.isfinite(value) and value >= 0
    ):
        fail(name, f"must be a finite number ≥ 0; got {value!r}")
    if value > upper:
        fail(name, f"must be ≤ {upper:g}; got {value!r}")


def _vector_rule(size: int) -> str:
    return f"must be {size} finite numbers of magnitude ≤ {MAX_SETTING:g}"


def sum_is_finite(x: np.ndarray) -> bool:
    """Whether the entries of ``x`` sum to a finite number: the per-tick test of a reading. A
    NaN or ±inf fails it, and so do finite entries whose sum overflows (two joints at 1e308);
    Python floats overflow without numpy's warning."""
    return math.isfinite(sum(x.tolist()))


def real_array(value) -> np.ndarray:
    """``value`` as a float array (any shape).

    Raises:
        TypeError: ``value`` is complex (numpy would drop the imaginary part, with only a
            ComplexWarning), or not numbers at all (or ValueError, as numpy raises).
    """
    if np.iscomplexobj(value):
        raise TypeError("complex values are not joint positions, lengths or velocities")
    return np.asarray(value, dtype=float)


def finite_vector(value, what: str, size: int = 3, *, error=None) -> np.ndarray:
    """``value`` as a float array of shape (size,), if its components are finite numbers of
    magnitude ≤ :data:`MAX_SETTING`.

    Args:
        value: The argument (a list, a tuple or an array).
        what: Its name in the message, e.g. ``"fixture 'pivot': point_W"``.
        size: The length it must have.
        error: The exception type to raise; :class:`~vf_drake.errors.FixtureError` by default.

    Raises:
        error: ``"{what} must be 3 finite numbers of magnitude ≤ 1e+06; got [...]"``.
    """
    try:
        v = real_array(value).reshape(-1)
    except (TypeError, ValueError):
        v = None
    if v is None or v.shape != (size,) or not np.all(np.abs(v) <= MAX_SETTING):
        if error is None:
            from vf_drake.errors import FixtureError

            error = FixtureError
        shown = list(value) if isinstance(value, (list, tuple)) else np.asarray(value)
        raise error(f"{what} {_vector_rule(size)}; got {shown}")
    return v


def vector(fail, name: str, value, size: int = 3, *, nonzero: bool = False) -> None:
    """A list of ``size`` finite numbers of magnitude ≤ :data:`MAX_SETTING` (not all
    zero, if ``nonzero``)."""
    if len(value) != size or not all(
        isinstance(v, (int, float)) and math.isfinite(v) and abs(v) <= MAX_SETTING for v in value
    ):
        fail(name, f"{_vector_rule(size)}; got {value!r}")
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


def pose(fail, name: str, transform, *, in_world: bool = True) -> None:
    """A fixed Drake ``schema.Transform``: no random distribution in it, its translation and its
    rotation's numbers (``deg``, or ``angle_deg`` and a non-zero ``axis``) finite and of
    magnitude ≤ :data:`MAX_SETTING`; in world (no other ``base_frame``) if
    ``in_world``."""
    from pydrake.common.schema import Rotation

    if in_world and transform.base_frame not in (None, "", "world"):
        fail(
            f"{name}.base_frame",
            f"poses are given in the world frame; '{transform.base_frame}' is not supported",
        )
    if not transform.IsDeterministic():
        fail(name, "must be a fixed pose (a random distribution is not supported)")
    vector(fail, f"{name}.translation", transform.translation.tolist())
    rotation = transform.rotation.value
    if isinstance(rotation, Rotation.Rpy):
        vector(fail, f"{name}.rotation.deg", rotation.deg.tolist())
    elif isinstance(rotation, Rotation.AngleAxis):
        vector(fail, f"{name}.rotation.angle_deg", [rotation.angle_deg], size=1)
        vector(fail, f"{name}.rotation.axis", rotation.axis.tolist(), nonzero=True)
