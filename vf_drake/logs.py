"""The per-tick log of a trial, and its .npz file.

Every control tick is logged: time, measured joint state, command, status, fixture and goal
errors, the user input and its validity, the phase, and the surgeon's twist, intent and tremor.
:func:`SaveLogs` writes atomically (a temporary file, then a rename), so a reader never sees a
half-written file; the runner calls it on the way out of an interrupted or failed run too.
"""

import json
import os
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from vf_drake.errors import VfDrakeError


@dataclass
class TrialLog:
    """One trial, one row per control tick (SI units).

    Attributes:
        t: Time (s), shape (k,).
        q, v: Measured joint positions and velocities (rad or m, rad/s or m/s), (k, n).
        q_cmd: The commanded joint positions, (k, n).
        status: The controller's ``STATUS_FIELDS`` ([code, residual, tick_time_us,
            solve_time_us, solver_called, bound_active]), (k, 6).
        fixture_errors: Each fixture's signed error (m or rad), (k, F).
        goal_errors: The active phase's goal errors, (k, G).
        user_input: The controller's user input, [ω; v] (rad/s, m/s), (k, 6).
        input_valid: The validity flag, (k,).
        phase: The active phase, (k,).
        twist, intent: The surgeon's hand twist and intent, (k, 6).
        tremor: The surgeon's tremor displacement [rad; m], (k, 6).
        meta: Scenario name, seed, fixture and joint names, control period, ...
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_cmd: np.ndarray
    status: np.ndarray
    fixture_errors: np.ndarray
    goal_errors: np.ndarray
    user_input: np.ndarray
    input_valid: np.ndarray
    phase: np.ndarray
    twist: np.ndarray
    intent: np.ndarray
    tremor: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def ticks(self) -> int:
        return len(self.t)

    def truncated(self, k: int) -> "TrialLog":
        """The first k ticks."""
        return self.rows(slice(None, k))

    def rows(self, keep) -> "TrialLog":
        """The ticks ``keep`` selects (a boolean mask of shape (ticks,), indices or a slice)."""
        values = {name: getattr(self, name)[keep] for name in ARRAYS}
        return TrialLog(**values, meta=dict(self.meta))

    def robot_read(self) -> "TrialLog":
        """The ticks where the robot's state was read: a real robot's missing or stale state is
        logged as NaN, which no kinematics can score. The log itself if every tick was read."""
        read = np.all(np.isfinite(self.q), axis=1)
        return self if read.all() else self.rows(read)


#: The per-tick arrays of a TrialLog, in file order.
ARRAYS = tuple(f.name for f in fields(TrialLog) if f.name != "meta")


def SaveLogs(path, logs: list[TrialLog]) -> None:
    """Writes trials to ``path`` (.npz) atomically."""
    path = Path(path)
    arrays = {}
    for i, log in enumerate(logs):
        for name in ARRAYS:
            arrays[f"trial{i}.{name}"] = getattr(log, name)
        arrays[f"trial{i}.meta"] = np.array(json.dumps(log.meta))
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def LoadLogs(path) -> list[TrialLog]:
    """Reads the trials written by :func:`SaveLogs`.

    Raises:
        VfDrakeError: The file is missing, unreadable, damaged (e.g. truncated) or not a
            vf_drake log; the message names it.
    """
    if not Path(path).is_file():
        raise VfDrakeError(f"{path}: no such log file")
    logs = []
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):  # a lone array (.npy)
            raise VfDrakeError(f"{path}: not a vf_drake log (one array, not an .npz archive)")
        with data:
            i = 0
            while f"trial{i}.t" in data.files:
                values = {name: data[f"trial{i}.{name}"] for name in ARRAYS}
                meta = json.loads(str(data[f"trial{i}.meta"]))
                logs.append(TrialLog(**values, meta=meta))
                i += 1
    # What a damaged or foreign file raises: not a zip (BadZipFile), a member missing (KeyError),
    # damaged data (ValueError, zlib.error, EOFError), bad metadata (JSONDecodeError: ValueError).
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        why = f"{type(e).__name__}: {e}"
        raise VfDrakeError(f"{path}: not a readable vf_drake log ({why})") from None
    if not logs:
        raise VfDrakeError(f"{path}: not a vf_drake log (it holds no trials)")
    return logs
