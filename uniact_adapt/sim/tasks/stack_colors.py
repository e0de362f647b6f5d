"""`stack_colors`: "stack the <colour> cube on the <colour> cube", with three (easy) or four (hard)
cubes of different colours.

The instruction names both cubes, so which cube moves and where is language alone. The expert
grasps the named cube top-down, carries it over the other named cube, turns it to that cube's
yaw (modulo 90 degrees), releases it just above the top face and retreats.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Scene
from uniact_adapt.sim.tasks.base import TaskEpisode, TaskNeeds, register_task
from uniact_adapt.sim.tasks.tabletop import (
    CUBE_GRIP_OPENING,
    CUBE_SIZE,
    TabletopTask,
    cube_centres,
    distinct_colours,
    on_table,
    released,
    sample_layout,
    spawn_cubes,
)
from uniact_adapt.sim.tasks.top_down import CUBE_BELOW_TCP, RELEASE_CLEARANCE, TopDownArm
from uniact_adapt.sim.waypoints import ExpertCommand, finger_yaw, follow_waypoints, nearest_symmetric_yaw

CUBES = {"easy": 3, "hard": 4}


@dataclass
class StackColorsEpisode(TaskEpisode):
    scene: Scene
    robot: SimRobot
    cubes: dict[str, int]  # colour -> body
    top: str
    bottom: str

    @property
    def instruction(self) -> str:
        return f"stack the {self.top} cube on the {self.bottom} cube"

    def object_centres(self) -> list[np.ndarray]:
        return [self.scene.pose(body)[0] for body in self.cubes.values()]

    def success(self) -> bool:
        """The top cube rests on the bottom cube's top face (centre over it, within 8 mm of the
        face), released; the bottom cube stands on the table."""
        top, bottom = self.cubes[self.top], self.cubes[self.bottom]
        top_position, _ = self.scene.pose(top)
        bottom_position, bottom_rotation = self.scene.pose(bottom)
        local = bottom_rotation.T @ (top_position - bottom_position)
        over = abs(local[0]) <= CUBE_SIZE / 2 and abs(local[1]) <= CUBE_SIZE / 2
        on = abs(local[2] - CUBE_SIZE) <= 0.008
        return bool(
            over and on and on_table(self.scene, bottom) and self.scene.in_contact(top, bottom) and released(self.scene, self.robot, top)
        )

    def expert(self, kinematics: RobotKinematics, start: ExpertCommand) -> Iterator[ExpertCommand]:
        arm = TopDownArm(self.robot, kinematics, start)
        top_position, top_rotation = self.scene.pose(self.cubes[self.top])
        bottom_position, bottom_rotation = self.scene.pose(self.cubes[self.bottom])
        grasp_yaw = arm.grasp_yaw(finger_yaw(top_rotation))
        place_yaw = nearest_symmetric_yaw(finger_yaw(bottom_rotation), grasp_yaw, math.pi / 2)
        release_height = CUBE_SIZE + RELEASE_CLEARANCE + CUBE_SIZE / 2 + CUBE_BELOW_TCP
        waypoints = arm.pick(top_position[:2], grasp_yaw) + arm.place(bottom_position[:2], place_yaw, release_height)
        yield from follow_waypoints(kinematics, start, waypoints, self.robot.spec.control_rate_hz)


@register_task
class StackColors(TabletopTask):
    name = "stack_colors"
    summary = "stack the named cube on the other named cube (easy: three cubes; hard: four)"
    variants = tuple(CUBES)
    needs = TaskNeeds(opening=CUBE_GRIP_OPENING, region=(0.06, 0.17))

    def nameable_cubes(self, variant: str) -> int:
        return CUBES[variant]

    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> StackColorsEpisode:
        colours = distinct_colours(rng, CUBES[variant])
        region = self.region
        cubes = spawn_cubes(scene, rng, colours, sample_layout(lambda: cube_centres(rng, region, len(colours))))
        return StackColorsEpisode(scene, robot, cubes, top=colours[0], bottom=colours[1])
