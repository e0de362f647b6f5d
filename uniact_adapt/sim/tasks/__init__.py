"""Simulated tasks. The task registry imports every module of this package, so a module that
defines a `@register_task` class is all a new task needs."""

from uniact_adapt.sim.tasks.base import Task, TaskEpisode, get_task, register_task, task_names

__all__ = ["Task", "TaskEpisode", "get_task", "register_task", "task_names"]
