"""The tremor-attenuation figure: how much of the surgeon's 8–12 Hz tremor reaches the tool.

For each trial, the power in the tremor band of the command frame's motion — its position
p_WC(q) and its accumulated rotation, computed from the logged joint positions as the paper
measures with the encoders — is compared with the power in the same band of the surgeon's
tremor displacement (the logged ``tremor``), with Welch's method (:func:`scipy.signal.welch`,
1 s Hann segments, summed over the three axes)::

    attenuation = 10 log10(P_tremor / P_motion)   (dB; 20 dB = 1 % of the tremor power)

Both signals first go through the same zero-phase high-pass (4th-order Butterworth at half the
band's low edge, :func:`scipy.signal.sosfiltfilt`): the intended motion is slow but large
(millimetres against a 50 µm tremor), and without it the window's leakage would put a floor
under the figure. What is left in the band is the tremor that got through, plus any
high-frequency motion the controller itself makes (e.g. at a sharp turn), which counts against
the figure.

Two cases give no true figure. A trial whose robot held on most of its ticks passed no tremor
because it did not move: it gives none (a held run had read 251 dB). And motion below
:data:`MOTION_FLOOR` in the band (a fixture that pins the frame: the virtual RCM's tip) is
rounding, not tremor: it is taken at the floor, and the figure is a lower bound (``"lower_bound":
true``, printed "≥").
"""

import math

import numpy as np
from pydrake.math import RotationMatrix
from scipy import signal

from vf_drake.safety import Status

#: The physiological tremor band (Hz).
TREMOR_BAND_HZ = (8.0, 12.0)
#: Welch segment length (s): 1 Hz resolution, five bins in 8–12 Hz.
SEGMENT = 1.0
#: Trials shorter than this (s) give no figure.
MIN_DURATION = 0.5
#: Trials whose controller held on more than this share of the ticks give no figure.
MAX_HELD_SHARE = 0.5
#: The smallest motion in the band that is measured (RMS, m or rad): 1 nm, far under any
#: encoder's resolution; below it the figure is a lower bound.
MOTION_FLOOR = 1e-9


def band_power(x: np.ndarray, fs: float, band_hz=TREMOR_BAND_HZ) -> float:
    """The power of x in the band, summed over its columns (x's unit squared).

    Args:
        x: Samples, shape (k,) or (k, axes), at the rate fs.
        fs: The sample rate (Hz).
        band_hz: (low, high) (Hz), both included.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    high_pass = signal.butter(4, 0.5 * band_hz[0], btype="high", output="sos", fs=fs)
    x = signal.sosfiltfilt(high_pass, x, axis=0)
    nperseg = min(len(x), round(SEGMENT * fs))
    f, psd = signal.welch(x, fs=fs, nperseg=nperseg, detrend="linear", axis=0)
    inside = (f >= band_hz[0]) & (f <= band_hz[1])
    return float(np.sum(psd[inside]) * (f[1] - f[0]))


def accumulated_rotation(R_WF: list) -> np.ndarray:
    """The rotation vector accumulated tick by tick, Σ log(R_k R_{k−1}ᵀ), shape (k, 3) (rad).

    For small steps this is the integral of the angular velocity in world, so its band power
    compares with the tremor's rotation displacement.
    """
    out = np.zeros((len(R_WF), 3))
    for k in range(1, len(R_WF)):
        step = RotationMatrix(R_WF[k] @ R_WF[k - 1].T).ToAngleAxis()
        out[k] = out[k - 1] + step.angle() * step.axis()
    return out


def trial_attenuation(log, frame, kinematics, band_hz=TREMOR_BAND_HZ) -> dict:
    """One trial's attenuation of the translational and rotational tremor (dB).

    Args:
        log: A :class:`~vf_drake.logs.TrialLog`.
        frame: The command frame (a TaskFrame).
        kinematics: ``kinematics(frame, q) -> FrameKinematics``.

    Returns:
        ``{"translation": dB or None, "rotation": dB or None, "lower_bound": {kind: bool}}``;
        None where the trial is too short, its log too coarse to resolve the band (the log has
        one row per control tick: a 40 ms or 150 ms loop cannot see 12 Hz), the robot held on
        more than :data:`MAX_HELD_SHARE` of the ticks, or the surgeon has no tremor of that
        kind; a lower bound where the motion in the band is under :data:`MOTION_FLOOR`.
    """
    t = np.asarray(log.t, dtype=float)
    result = {"translation": None, "rotation": None}
    result["lower_bound"] = {"translation": False, "rotation": False}
    if len(t) < 2 or t[-1] - t[0] < MIN_DURATION:
        return result
    codes = np.asarray(log.status, dtype=float)[:, 0]
    moved = np.isin(codes, [float(s) for s in Status if s.moves])
    if np.mean(~moved) > MAX_HELD_SHARE:
        return result
    fs = 1.0 / float(np.median(np.diff(t)))
    if fs <= 2.0 * band_hz[1]:
        return result
    frames = [kinematics(frame, q) for q in log.q]
    motion = {
        "translation": np.array([k.p_WF for k in frames]),
        "rotation": accumulated_rotation([k.R_WF for k in frames]),
    }
    tremor = {"translation": log.tremor[:, 3:], "rotation": log.tremor[:, :3]}
    for kind in ("translation", "rotation"):
        reference = band_power(tremor[kind], fs, band_hz)
        if reference <= 0.0:
            continue
        passed = band_power(motion[kind], fs, band_hz)
        result["lower_bound"][kind] = passed < MOTION_FLOOR**2
        result[kind] = 10.0 * math.log10(reference / max(passed, MOTION_FLOOR**2))
    return result


def TremorAttenuation(logs, frame, kinematics, band_hz=TREMOR_BAND_HZ) -> dict:
    """The metrics entries ``tremor_attenuation_db`` and ``tremor_attenuation_angular_db``.

    Each is ``{"mean", "std", "min", "unit": "dB", "band_hz", "frame", "lower_bound"}`` over
    the trials (``min`` is the worst trial; ``lower_bound`` if some trial's motion was under
    :data:`MOTION_FLOOR`, so that the figures are at least these), or None when no trial gives
    a figure.
    """
    per_trial = [trial_attenuation(log, frame, kinematics, band_hz) for log in logs]
    out = {}
    for kind, key in (
        ("translation", "tremor_attenuation_db"),
        ("rotation", "tremor_attenuation_angular_db"),
    ):
        figured = [r for r in per_trial if r[kind] is not None]
        if not figured:
            out[key] = None
            continue
        values = np.array([r[kind] for r in figured])
        out[key] = {
            "mean": float(np.mean(values)),
            "std": float(np.std(values)),
            "min": float(np.min(values)),
            "unit": "dB",
            "band_hz": list(band_hz),
            "frame": frame.name,
            "lower_bound": any(r["lower_bound"][kind] for r in figured),
        }
    return out
