"""`lift`: "lift the <colour> cube", with two (easy) or three (hard) cubes of different colours.

Only the instruction says which cube; the others must stay on the table. The expert grasps the
named cube top-down (the yaw closest to its own, by the cube's 90-degree symmetry) and lifts it
to the transfer height, where it holds it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace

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
    sample_layout,
    spawn_cubes,
)
from uniact_adapt.sim.tasks.top_down import TopDownArm
from uniact_adapt.sim.waypoints import ExpertCommand, finger_yaw, follow_waypoints

CUBES = {"easy": 2, "hard": 3}
LIFTED = 0.05  # how far above the table the cube's bottom must be


@dataclass
class LiftEpisode(TaskEpisode):
    scene: Scene
    robot: SimRobot
    cubes: dict[str, int]  # colour -> body
    target: str

    @property
    def instruction(self) -> str:
        return f"lift the {self.target} cube"

    def success(self) -> bool:
        """The named cube is held at least 5 cm above the table; every other cube is on it."""
        cube = self.cubes[self.target]
        lifted = self.scene.pose(cube)[0][2] - CUBE_SIZE / 2 >= LIFTED
        others_down = all(on_table(self.scene, body) for colour, body in self.cubes.items() if colour != self.target)
        return bool(lifted and self.robot.touches(cube) and others_down)

    def object_centres(self) -> list[np.ndarray]:
        """The named cube first (`build` spawns it first), then the others."""
        return [self.scene.pose(body)[0] for body in self.cubes.values()]

    def expert(self, kinematics: RobotKinematics, start: ExpertCommand) -> Iterator[ExpertCommand]:
        arm = TopDownArm(self.robot, kinematics, start)
        position, rotation = self.scene.pose(self.cubes[self.target])
        waypoints = arm.pick(position[:2], arm.grasp_yaw(finger_yaw(rotation)))
        # Hold still at the top, so that the last frames show the goal reached.
        waypoints[-1] = replace(waypoints[-1], hold=5)
        yield from follow_waypoints(kinematics, start, waypoints, self.robot.spec.control_rate_hz)


@register_task
class Lift(TabletopTask):
    name = "lift"
    summary = "lift the cube of the named colour (easy: two cubes; hard: three)"
    variants = tuple(CUBES)
    needs = TaskNeeds(opening=CUBE_GRIP_OPENING, region=(0.06, 0.17))

    def nameable_cubes(self, variant: str) -> int:
        return CUBES[variant]

    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> LiftEpisode:
        colours = distinct_colours(rng, CUBES[variant])
        region = self.region
        cubes = spawn_cubes(scene, rng, colours, sample_layout(lambda: cube_centres(rng, region, len(colours))))
        return LiftEpisode(scene, robot, cubes, target=colours[0])
