"""The exceptions vf_drake raises.

Every error the library raises on purpose derives from :class:`VfDrakeError`, so a caller (the CLI,
a notebook, a hardware bridge) can catch one type and show its one-line message. A message says
what was wrong and, where there is a finite set, the valid choices.
"""


class VfDrakeError(Exception):
    """Base class of every error raised on purpose by vf_drake."""


class FixtureError(VfDrakeError, ValueError):
    """A fixture, task frame or joint limit was given invalid parameters."""


class SolverError(VfDrakeError, ValueError):
    """A solver was requested that does not exist, is unavailable, or cannot hold the bounds."""


class ModelError(VfDrakeError):
    """A robot, tool or phantom model could not be found or does not have what was asked of it."""


class ScenarioError(VfDrakeError, ValueError):
    """A scenario file or value is malformed; the message names the file and the field."""


class SimulationError(VfDrakeError, RuntimeError):
    """A simulation stopped before its end because Drake raised while stepping it (e.g. the
    dynamic plant's solver diverged).

    Attributes:
        logs: The trials' :class:`~vf_drake.logs.TrialLog` so far, the stopped one's up to its
            last tick (set by :func:`~vf_drake.simulation.RunScenario`).
    """

    def __init__(self, message: str, logs=()):
        super().__init__(message)
        self.logs = list(logs)


def format_choices(choices) -> str:
    """Returns ``'a', 'b' or 'c'`` for an error message listing valid choices."""
    quoted = [f"'{c}'" for c in choices]
    if len(quoted) <= 1:
        return "".join(quoted)
    return ", ".join(quoted[:-1]) + " or " + quoted[-1]


def first_line(error: BaseException) -> str:
    """The first line of ``error``'s message (Drake's run to many), or its type's name if it
    has none."""
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
