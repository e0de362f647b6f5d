"""What a simulated task is, and the registry that finds tasks by name.

A task is a description (name, variants, what it needs of a robot) that builds one
`TaskEpisode` per episode: the objects it spawned, the language instruction, the success check
and a scripted expert. Keeping per-episode state in the episode object (not the task) means a
task can be shared by many environments and worker processes.

No task names the robots it runs on. It declares what it needs (`TaskNeeds`: arms, how far the
gripper opens, how much table the arm serves top-down), and `get_task` checks that against the
robot's measured geometry (`reach.RobotGeometry`), refusing with the numbers when it falls short.

A new task is one new module in `uniact_adapt.sim.tasks` with a `@register_task` class; the
package imports every module in it, so nothing else changes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from uniact_adapt.errors import UniactError
from uniact_adapt.registry import Registry
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Scene
from uniact_adapt.sim.waypoints import ExpertCommand

if TYPE_CHECKING:
    from uniact_adapt.sim.tasks.reach import RobotGeometry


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


@dataclass(frozen=True)
class TaskNeeds:
    """What a task asks of a robot."""

    arms: int = 1
    # How far (m) every arm's gripper must open for the task's objects; None: no gripper needed.
    opening: float | None = None
    # The smallest sides (m) of the first arm's top-down object region, the shorter first, either
    # way round (a narrow arc of a small arm holds objects along its length); None: the task
    # places its objects itself (and checks them in `Task.refusal`).
    region: tuple[float, float] | None = None
    # Per arm, world (x, y) points where the task's objects stand at fixed places (bimanual tasks):
    # the arm must point its TCP straight down over each.
    places: tuple[tuple[tuple[float, float], ...], ...] = ()


class Task(ABC):
    name: ClassVar[str]
    summary: ClassVar[str]
    variants: ClassVar[tuple[str, ...]]
    needs: ClassVar[TaskNeeds]

    def __init__(self, geometry: RobotGeometry | None = None):
        """`geometry`: the robot the task will be built for (None: only described, never built)."""
        self.geometry = geometry

    def refusal(self, geometry: RobotGeometry) -> str | None:
        """Why the task cannot run on this robot, in numbers, or None when it can."""
        spec, needs = geometry.spec, self.needs
        if geometry.arm_count != needs.arms:
            return f"it needs {needs.arms} arm(s), the robot has {geometry.arm_count}"
        for index, arm in enumerate(spec.arms if needs.opening is not None else []):
            opening = geometry.opening(index)
            if opening is None:
                return f"it needs a gripper, arm {arm.name!r} has none (robot.yaml arms[{index}].gripper)"
            if opening < needs.opening:
                return (
                    f"the gripper of arm {arm.name!r} opens {opening * 1000:.0f} mm, the task's objects need "
                    f"{needs.opening * 1000:.0f} mm (robot.yaml arms[{index}].gripper open/closed)"
                )
        for index, points in enumerate(needs.places):
            for xy, reached in zip(points, geometry.reaches(index, points)):
                if not reached:
                    return (
                        f"arm {spec.arms[index].name!r} cannot point its TCP straight down over x {xy[0]:.2f}, y {xy[1]:.2f} m "
                        f"(world), where the task's objects stand; place the arms with base_pose in robot.yaml"
                    )
        if needs.region is not None:
            region = geometry.region(0)
            if region is None:
                return geometry.no_region_reason(0)
            size = (region.x[1] - region.x[0], region.y[1] - region.y[0])
            if not region.holds(needs.region):
                return (
                    f"the top-down object region of arm {spec.arms[0].name!r} is {size[0]:.2f} x {size[1]:.2f} m "
                    f"(x {region.x[0]:.2f}..{region.x[1]:.2f}, y {region.y[0]:.2f}..{region.y[1]:.2f}), the task needs at least "
                    f"{needs.region[0]:.2f} x {needs.region[1]:.2f} m (either way round)"
                )
        return None

    @property
    def region(self):
        """The first arm's object region (for tasks built with a geometry)."""
        if self.geometry is None:
            raise UniactError(f"task {self.name!r} was made without a robot geometry and cannot be built")
        return self.geometry.region(0)

    def nameable_cubes(self, variant: str) -> int:
        """How many of an episode's first `object_centres` are cubes that the instruction's first
        colour word could name (the named one first): putting another one's colour in its place
        asks for that cube instead. Pretraining's counterfactual instructions rely on it; 0: none."""
        return 0

    @abstractmethod
    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> TaskEpisode:
        """Spawn this episode's objects (every random choice from `rng`) and return the episode."""


_TASKS: Registry[type[Task]] = Registry("task", package="uniact_adapt.sim.tasks", order=lambda cls: cls.name)
register_task = _TASKS.register


def task_names() -> list[str]:
    return _TASKS.names()


def get_task(name: str, geometry: RobotGeometry | None = None, variant: str | None = None) -> Task:
    """The named task, checked against a robot's geometry and a variant when given."""
    if name not in _TASKS:
        raise UniactError(f"unknown task {name!r}; tasks: {', '.join(task_names())}")
    task = _TASKS[name](geometry)
    reason = task.refusal(geometry) if geometry is not None else None
    if reason is not None:
        raise UniactError(f"task {name!r} cannot run on robot {geometry.spec.name!r}: {reason}")
    if variant is not None and variant not in task.variants:
        raise UniactError(f"task {name!r} has no variant {variant!r}; variants: {', '.join(task.variants)}")
    return task
