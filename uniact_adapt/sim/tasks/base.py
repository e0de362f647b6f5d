"""What a simulated task is, and the registry that finds tasks by name.

A task is a stateless description (name, variants, the robots it supports) that builds one
`TaskEpisode` per episode: the objects it spawned, the language instruction, the success check
and a scripted expert. Keeping per-episode state in the episode object (not the task) means a
task can be shared by many environments and worker processes.

A new task is one new module in `uniact_adapt.sim.tasks` with a `@register_task` class; the
package imports every module in it, so nothing else changes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from uniact_adapt.errors import UniactError
from uniact_adapt.registry import Registry
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import RobotSpec
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Scene
from uniact_adapt.sim.waypoints import ExpertCommand


class TaskEpisode(ABC):
    """One episode of a task, after its objects were spawned."""

    # What the robot is asked to do; for tasks whose instruction picks the behaviour (which cube
    # to stack) it is the only way a policy can know.
    instruction: str

    @abstractmethod
    def success(self) -> bool:
        """Whether the goal holds in the scene's current state."""

    @abstractmethod
    def object_centres(self) -> list[np.ndarray]:
        """World positions (3,) of the task's objects and drawn targets, in a fixed order
        (clutter excluded); recorded as image positions for the pretraining's object loss."""

    @abstractmethod
    def expert(self, kinematics: RobotKinematics, start: ExpertCommand) -> Iterator[ExpertCommand]:
        """A scripted policy: one command (all arms' joint targets and gripper openings) per
        control tick, starting from the command in force at `start`; it ends when done."""


class Task(ABC):
    name: ClassVar[str]
    summary: ClassVar[str]
    variants: ClassVar[tuple[str, ...]]
    # Robot spec names the expert was built and measured for (see `supports`).
    robots: ClassVar[tuple[str, ...]]
    def supports(self, spec: RobotSpec) -> bool:
        """Whether the task runs on this robot; override with a predicate (e.g. every one-arm
        robot with a gripper) for tasks that are not tied to named robots."""
        return spec.name in self.robots

    def nameable_cubes(self, variant: str) -> int:
        """How many of an episode's first `object_centres` are cubes that the instruction's first
        colour word could name (the named one first): putting another one's colour in its place
        asks for that cube instead. Pretraining's counterfactual instructions rely on it; 0: none."""
        return 0

    @abstractmethod
    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> TaskEpisode:
        """Spawn this episode's objects (every random choice from `rng`) and return the episode."""


_TASKS: Registry[type[Task]] = Registry("task")
register_task = _TASKS.register


def task_names() -> list[str]:
    return sorted(_TASKS.names())


def get_task(name: str, spec: RobotSpec | None = None, variant: str | None = None) -> Task:
    """The named task, checked against a robot and a variant when given."""
    if name not in _TASKS:
        raise UniactError(f"unknown task {name!r}; tasks: {', '.join(task_names())}")
    task = _TASKS[name]()
    if spec is not None and not task.supports(spec):
        supported = ", ".join(task.robots) or "see the task's supports()"
        raise UniactError(f"task {name!r} does not support robot {spec.name!r}; it supports: {supported}")
    if variant is not None and variant not in task.variants:
        raise UniactError(f"task {name!r} has no variant {variant!r}; variants: {', '.join(task.variants)}")
    return task
