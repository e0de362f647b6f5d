"""`pick_place`: "put the <colour> cube in the <colour> tray", with two trays and two (easy) or
three (hard) cubes, every object a different colour.

The instruction names the cube and the tray. Trays are fixed open boxes with rims lower than the
fingertips of a grasp, so they may stand next to a cube. The expert grasps the named cube
top-down, carries it over the named tray, turns it to the tray's yaw (modulo 90 degrees) and
drops it from 1 cm above the rims.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Scene, place_apart
from uniact_adapt.sim.tasks.base import TaskEpisode, TaskNeeds, register_task
from uniact_adapt.sim.tasks.tabletop import (
    CUBE_GRIP_OPENING,
    CUBE_RADIUS,
    CUBE_SIZE,
    TabletopTask,
    Tray,
    cube_centres,
    distinct_colours,
    released,
    sample_layout,
    spawn_cubes,
)
from uniact_adapt.sim.tasks.top_down import CUBE_BELOW_TCP, TopDownArm
from uniact_adapt.sim.waypoints import ExpertCommand, finger_yaw, follow_waypoints, nearest_symmetric_yaw

CUBES = {"easy": 2, "hard": 3}
TRAYS = 2
TRAY = Tray()
DROP_HEIGHT = 0.01  # of the cube's bottom above the rims


@dataclass
class PickPlaceEpisode(TaskEpisode):
    scene: Scene
    robot: SimRobot
    cubes: dict[str, int]  # colour -> body
    trays: dict[str, int]
    cube: str
    tray: str

    @property
    def instruction(self) -> str:
        return f"put the {self.cube} cube in the {self.tray} tray"

    def object_centres(self) -> list[np.ndarray]:
        return [self.scene.pose(body)[0] for body in (*self.cubes.values(), *self.trays.values())]

    def success(self) -> bool:
        """The named cube lies in the named tray, released."""
        cube = self.cubes[self.cube]
        return TRAY.holds(self.scene, self.trays[self.tray], cube) and released(self.scene, self.robot, cube)

    def expert(self, kinematics: RobotKinematics, start: ExpertCommand) -> Iterator[ExpertCommand]:
        arm = TopDownArm(self.robot, kinematics, start)
        cube_position, cube_rotation = self.scene.pose(self.cubes[self.cube])
        tray_position, tray_rotation = self.scene.pose(self.trays[self.tray])
        grasp_yaw = arm.grasp_yaw(finger_yaw(cube_rotation))
        place_yaw = nearest_symmetric_yaw(finger_yaw(tray_rotation), grasp_yaw, math.pi / 2)
        release_height = TRAY.top + DROP_HEIGHT + CUBE_SIZE / 2 + CUBE_BELOW_TCP
        waypoints = arm.pick(cube_position[:2], grasp_yaw) + arm.place(tray_position[:2], place_yaw, release_height)
        yield from follow_waypoints(kinematics, start, waypoints, self.robot.spec.control_rate_hz)


@register_task
class PickPlace(TabletopTask):
    name = "pick_place"
    summary = "put the named cube in the named tray (two trays; easy: two cubes, hard: three)"
    variants = tuple(CUBES)
    needs = TaskNeeds(opening=CUBE_GRIP_OPENING, region=(0.14, 0.20))

    def nameable_cubes(self, variant: str) -> int:
        return CUBES[variant]

    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> PickPlaceEpisode:
        region = self.region
        colours = distinct_colours(rng, CUBES[variant] + TRAYS)
        cube_colours, tray_colours = colours[:-TRAYS], colours[-TRAYS:]

        def layout() -> tuple[list[np.ndarray], list[np.ndarray]]:
            cubes = cube_centres(rng, region, len(cube_colours))
            # Trays only must not overlap a cube: their rims pass under the fingertips.
            occupied = [(xy, CUBE_RADIUS) for xy in cubes]
            return cubes, place_apart(rng, [TRAY.footprint_radius] * TRAYS, region.x, region.y, gap=0.005, occupied=occupied)

        cube_xy, tray_xy = sample_layout(layout)
        cubes = spawn_cubes(scene, rng, cube_colours, cube_xy)
        trays = {colour: TRAY.spawn(scene, colour, xy, rng.uniform(-math.pi / 4, math.pi / 4)) for colour, xy in zip(tray_colours, tray_xy)}
        return PickPlaceEpisode(scene, robot, cubes, trays, cube=cube_colours[0], tray=tray_colours[0])
