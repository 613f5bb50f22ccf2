"""The tasks a scenario can run: a plain list of fixtures, and the paper's applications.

Every module in this package that defines a :class:`~vf_drake.tasks.base.Task` subclass with a
``config_type`` is a task; a scenario selects one with its config's YAML tag, e.g.
``task: !VirtualRcmTask {...}``. Adding a task is adding a module here.
"""

import importlib
import inspect
import pkgutil
import typing

from vf_drake.tasks.base import Series, Task, TaskContext, Visual


def _discover() -> dict:
    tasks = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name == "base":
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if issubclass(cls, Task) and cls is not Task and cls.__module__ == module.__name__:
                tasks[cls.config_type] = cls
    return tasks


#: Task config type → Task class.
TASKS = _discover()

#: The type of a scenario's ``task`` field: any task config, selected by its YAML tag.
TaskConfig = typing.Union[tuple(TASKS)]  # noqa: UP007 — built at run time from the registry


def task_config_names() -> list[str]:
    """The YAML tags a scenario's ``task`` may carry (without the ``!``)."""
    return [config.__name__ for config in TASKS]


def MakeTask(config, context: TaskContext) -> Task:
    """Builds the task for a scenario's task config."""
    return TASKS[type(config)](config, context)


__all__ = ["TASKS", "MakeTask", "Series", "Task", "TaskConfig", "TaskContext", "Visual"]
