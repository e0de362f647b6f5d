"""Simulated tasks. Every module of this package is imported here, so a module that defines a
`@register_task` class is all a new task needs."""

import importlib
import pkgutil

from uniact_adapt.sim.tasks.base import Task, TaskEpisode, get_task, register_task, task_names

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["Task", "TaskEpisode", "get_task", "register_task", "task_names"]
