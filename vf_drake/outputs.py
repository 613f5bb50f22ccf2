"""Output files (logs, metrics, figures, replays, bench results), checked before a run: a bad
name must not cost a long run's results."""

import tempfile
from pathlib import Path

from vf_drake.errors import ScenarioError


def CheckWritable(name: str, path) -> None:
    """Raises ScenarioError (naming ``name``, e.g. ``argument --log``) unless the file ``path``
    can be written; its folder is made if need be. None (not asked for) passes."""
    if path is None:
        return
    folder = Path(path).resolve().parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ScenarioError(f"{name}: cannot make {folder}: {e.strerror}") from None
    if Path(path).is_dir():
        raise ScenarioError(f"{name}: cannot write {path}: it is a folder")
    try:  # a file made and removed: permission bits do not bind root, nor say /proc is read-only
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise ScenarioError(f"{name}: cannot write {path}: {e.strerror}") from None
