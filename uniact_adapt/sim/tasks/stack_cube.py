"""`stack_cube`: the UniAct paper's AIRBOT task, "stack the small cube on the cuboid".

- easy: a 3 cm cube and an 8 x 5 x 3 cm cuboid at random non-overlapping poses in the arm's
  top-down object region (the AIRBOT's: x in [0.20, 0.36] m, y in [-0.12, 0.12] m of the world,
  the robot base at the origin).
- hard: the same plus 3-6 clutter objects (boxes, cylinders, spheres of random size and colour)
  that neither overlap each other nor stand where the fingers go, in the region widened by
  `CLUTTER_MARGIN`.

The expert grasps the cube top-down with the fingers on two faces (the yaw closest to its own,
by the cube's 90-degree symmetry), lifts it to 0.12 m, places it aligned with the cuboid and
retreats; pre-grasp and lift heights stay within the 0.11-0.13 m the AIRBOT reaches over the
whole region.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Primitive, Scene, p, place_apart
from uniact_adapt.sim.tasks.base import TaskEpisode, TaskNeeds, register_task
from uniact_adapt.sim.tasks.tabletop import CUBE_GRIP_OPENING, TabletopTask
from uniact_adapt.sim.waypoints import (
    ArmGoal,
    ExpertCommand,
    Waypoint,
    finger_yaw,
    follow_waypoints,
    nearest_symmetric_yaw,
    top_down_rotation,
)

INSTRUCTION = "stack the small cube on the cuboid"
CUBE = Primitive("box", (0.03, 0.03, 0.03), (0.85, 0.12, 0.1, 1.0), mass=0.05)
# Heavier than the cube so that placing the cube does not push it.
CUBOID = Primitive("box", (0.08, 0.05, 0.03), (0.1, 0.3, 0.85, 1.0), mass=0.3)
# How far clutter may stand beyond the object region: nearer the base, farther out, to each side (m).
CLUTTER_MARGIN = (0.06, 0.08, 0.08)
# Open fingers reach about 5 cm from the grasped cube's centre, whatever the yaw: clutter stays
# outside this radius around the cube and the cuboid, and the cuboid outside it around the cube.
FINGER_REACH = 0.055
CLUTTER_COLOURS = [  # none of them red or blue, so the cube and the cuboid stay recognisable
    (0.2, 0.7, 0.25),
    (0.95, 0.8, 0.15),
    (0.95, 0.5, 0.1),
    (0.55, 0.3, 0.7),
    (0.92, 0.92, 0.9),
    (0.2, 0.75, 0.8),
    (0.45, 0.3, 0.2),
    (0.95, 0.55, 0.7),
]

SAFE_HEIGHT = 0.12  # pre-grasp, lift and transfer height of the TCP above the table
# The TCP sits 1 cm above the fingertips; grasping with it 2.2 cm above the table keeps the
# fingertips 1.2 cm clear of the table and holds the cube 0.7 cm below the TCP.
GRASP_HEIGHT = 0.022
CUBE_BELOW_TCP = GRASP_HEIGHT - CUBE.height / 2
PLACE_CLEARANCE = 0.004  # the cube is released just above the cuboid
APPROACH_SPEED = 0.08  # m/s on the final descents


def _clutter(rng: np.random.Generator) -> Primitive:
    shape = ["box", "cylinder", "sphere"][rng.integers(3)]
    rgba = (*np.clip(np.array(CLUTTER_COLOURS[rng.integers(len(CLUTTER_COLOURS))]) + rng.uniform(-0.05, 0.05, 3), 0, 1).round(3), 1.0)
    if shape == "box":
        size = tuple(rng.uniform([0.02, 0.02, 0.02], [0.05, 0.05, 0.05]).round(4))
    elif shape == "cylinder":
        size = tuple(rng.uniform([0.015, 0.02], [0.025, 0.06]).round(4))
    else:
        size = (round(float(rng.uniform(0.015, 0.025)), 4),)
    return Primitive(shape, size, rgba, mass=0.1)


class StackCubeEpisode(TaskEpisode):
    instruction = INSTRUCTION

    def __init__(self, scene: Scene, robot: SimRobot, cube: int, cuboid: int):
        self.scene, self.robot, self.cube, self.cuboid = scene, robot, cube, cuboid

    def object_centres(self) -> list[np.ndarray]:
        return [self.scene.pose(body)[0] for body in (self.cube, self.cuboid)]

    def success(self) -> bool:
        """The cube rests on the cuboid's top face, released: centre over the face, bottom on the
        top (within 8 mm), touching the cuboid and not the robot, the gripper open, at rest."""
        cube_position, _ = self.scene.pose(self.cube)
        cuboid_position, cuboid_rotation = self.scene.pose(self.cuboid)
        local = cuboid_rotation.T @ (cube_position - cuboid_position)
        over_top = abs(local[0]) <= CUBOID.size[0] / 2 and abs(local[1]) <= CUBOID.size[1] / 2
        on_top = abs(local[2] - (CUBOID.height + CUBE.height) / 2) <= 0.008
        speed = np.linalg.norm(p.getBaseVelocity(self.cube, physicsClientId=self.scene.client)[0])
        return bool(
            over_top
            and on_top
            and speed < 0.05
            and self.scene.in_contact(self.cube, self.cuboid)
            and not self.robot.touches(self.cube)
            and self.robot.gripper_openings()[0] > 0.5
        )

    def expert(self, kinematics: RobotKinematics, start: ExpertCommand) -> Iterator[ExpertCommand]:
        arm = kinematics.arms[0]
        base_position, base_rotation = self.robot.frame_pose(arm.arm.base_frame)

        def goal(world_xy: np.ndarray, height: float, yaw: float, gripper: float) -> ArmGoal:
            """A top-down TCP goal given in world coordinates, expressed in the arm's base frame."""
            world = np.array([world_xy[0], world_xy[1], height])
            return ArmGoal(base_rotation.T @ (world - base_position), base_rotation.T @ top_down_rotation(yaw), gripper)

        cube_position, cube_rotation = self.scene.pose(self.cube)
        cuboid_position, cuboid_rotation = self.scene.pose(self.cuboid)
        own_yaw = finger_yaw(base_rotation @ arm.fk(np.asarray(start.q)[: arm.arm.dof])[1])
        grasp_yaw = nearest_symmetric_yaw(finger_yaw(cube_rotation), own_yaw, math.pi / 2)
        place_yaw = nearest_symmetric_yaw(finger_yaw(cuboid_rotation), grasp_yaw, math.pi / 2)
        place_height = CUBOID.height + PLACE_CLEARANCE + CUBE.height / 2 + CUBE_BELOW_TCP
        cube_xy, cuboid_xy = cube_position[:2], cuboid_position[:2]
        waypoints = [
            Waypoint((goal(cube_xy, SAFE_HEIGHT, grasp_yaw, 1.0),)),
            Waypoint((goal(cube_xy, GRASP_HEIGHT, grasp_yaw, 1.0),), speed=APPROACH_SPEED),
            Waypoint((goal(cube_xy, GRASP_HEIGHT, grasp_yaw, 0.0),), hold=3),
            Waypoint((goal(cube_xy, SAFE_HEIGHT, grasp_yaw, 0.0),)),
            Waypoint((goal(cuboid_xy, SAFE_HEIGHT, place_yaw, 0.0),)),
            Waypoint((goal(cuboid_xy, place_height, place_yaw, 0.0),), speed=APPROACH_SPEED),
            Waypoint((goal(cuboid_xy, place_height, place_yaw, 1.0),), hold=2),
            Waypoint((goal(cuboid_xy, SAFE_HEIGHT, place_yaw, 1.0),)),
        ]
        yield from follow_waypoints(kinematics, start, waypoints, self.robot.spec.control_rate_hz)


@register_task
class StackCube(TabletopTask):
    name = "stack_cube"
    summary = "stack the small cube on the cuboid (easy: two objects; hard: 3-6 clutter objects)"
    variants = ("easy", "hard")
    needs = TaskNeeds(opening=CUBE_GRIP_OPENING, region=(0.06, 0.12))

    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> StackCubeEpisode:
        region = self.region
        cube_xy, cuboid_xy = place_apart(rng, [FINGER_REACH, CUBOID.footprint_radius], region.x, region.y, gap=0.005)
        cube = scene.spawn(CUBE, cube_xy, yaw=rng.uniform(-math.pi / 4, math.pi / 4))
        cuboid = scene.spawn(CUBOID, cuboid_xy, yaw=rng.uniform(-math.pi / 2, math.pi / 2))
        if variant == "hard":
            clutter = [_clutter(rng) for _ in range(rng.integers(3, 7))]
            keep_out = [(cube_xy, FINGER_REACH), (cuboid_xy, max(FINGER_REACH, CUBOID.footprint_radius))]
            near, far, side = CLUTTER_MARGIN
            clutter_x, clutter_y = (region.x[0] - near, region.x[1] + far), (region.y[0] - side, region.y[1] + side)
            centres = place_apart(rng, [c.footprint_radius for c in clutter], clutter_x, clutter_y, gap=0.01, occupied=keep_out)
            for primitive, xy in zip(clutter, centres):
                scene.spawn(primitive, xy, yaw=rng.uniform(-math.pi, math.pi))
        return StackCubeEpisode(scene, robot, cube, cuboid)
