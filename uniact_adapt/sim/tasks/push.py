"""`push`: "push the <colour> cube onto the <colour> square", with two coloured squares drawn on
the table and two (easy) or three (hard) cubes, every object a different colour.

The named cube starts 8-14 cm from its square, a face turned toward it (within 6 degrees), and
the other cubes stand clear of the path. The expert closes the gripper, lowers the fingertips
to 5 mm above the table behind the cube, pushes it through its centre until it covers the
square's centre, backs off and rises. Pushing, unlike grasping, keeps the cube on the table: a
policy has to control the contact, not only reach a pose.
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
    CUBE_RADIUS,
    CUBE_SIZE,
    Region,
    TabletopTask,
    at_rest,
    cube_centres,
    distinct_colours,
    in_rectangle,
    on_table,
    sample_layout,
    spawn_cube,
    spawn_cubes,
    spawn_marker,
)
from uniact_adapt.sim.tasks.top_down import APPROACH_SPEED, TRANSFER_HEIGHT, TopDownArm
from uniact_adapt.sim.waypoints import ExpertCommand, follow_waypoints

CUBES = {"easy": 2, "hard": 3}
SQUARES = 2
SQUARE_SIDE = 0.07
PUSH_DISTANCE = (0.08, 0.14)  # cube centre to square centre (m)
PUSHER_HALF_WIDTH = 0.01  # closed fingers, from the TCP to their face across the push
START_GAP = 0.02  # between the fingers and the cube before the push
PUSH_HEIGHT = 0.015  # TCP height while pushing: the fingertips 5 mm above the table
PUSH_SPEED = 0.05
# Cube on table (friction is the product of the two): a cube pushed at height h tips over when
# h > (side / 2) / friction, so the pushed cubes slide on 0.4 where a grasped one needs 1.2.
PUSHED_FRICTION = 0.4
BACK_OFF = 0.02
PATH_MARGIN = 0.01  # between the swept path and another cube


@dataclass
class PushEpisode(TaskEpisode):
    scene: Scene
    robot: SimRobot
    cubes: dict[str, int]  # colour -> body
    squares: dict[str, tuple[np.ndarray, float]]  # colour -> centre (x, y) and yaw; the squares do not move
    cube: str
    square: str

    @property
    def instruction(self) -> str:
        return f"push the {self.cube} cube onto the {self.square} square"

    def object_centres(self) -> list[np.ndarray]:
        return [self.scene.pose(body)[0] for body in self.cubes.values()] + [
            np.array([*centre, 0.0]) for centre, _ in self.squares.values()
        ]

    def success(self) -> bool:
        """The named cube's centre is over the named square, on the table, at rest, and the robot
        no longer touches it."""
        body = self.cubes[self.cube]
        centre, yaw = self.squares[self.square]
        return bool(
            in_rectangle(self.scene.pose(body)[0], centre, yaw, (SQUARE_SIDE, SQUARE_SIDE))
            and on_table(self.scene, body)
            and at_rest(self.scene, body)
            and not self.robot.touches(body)
        )

    def expert(self, kinematics: RobotKinematics, start: ExpertCommand) -> Iterator[ExpertCommand]:
        arm = TopDownArm(self.robot, kinematics, start)
        cube_xy = self.scene.pose(self.cubes[self.cube])[0][:2]
        square_xy = self.squares[self.square][0]
        direction = (square_xy - cube_xy) / np.linalg.norm(square_xy - cube_xy)
        # The finger axis across the push, so the fingers' broad side meets the cube's face.
        yaw = arm.grasp_yaw(math.atan2(direction[1], direction[0]) + math.pi / 2, period=math.pi)
        behind = CUBE_SIZE / 2 + PUSHER_HALF_WIDTH
        start_xy = cube_xy - direction * (behind + START_GAP)
        end_xy = square_xy - direction * behind
        back_xy = end_xy - direction * BACK_OFF
        waypoints = [
            arm.waypoint((*start_xy, TRANSFER_HEIGHT), yaw, 0.0),
            arm.waypoint((*start_xy, PUSH_HEIGHT), yaw, 0.0, speed=APPROACH_SPEED),
            arm.waypoint((*end_xy, PUSH_HEIGHT), yaw, 0.0, speed=PUSH_SPEED, hold=2),
            arm.waypoint((*back_xy, PUSH_HEIGHT), yaw, 0.0, speed=APPROACH_SPEED),
            arm.waypoint((*back_xy, TRANSFER_HEIGHT), yaw, 0.0),
        ]
        yield from follow_waypoints(kinematics, start, waypoints, self.robot.spec.control_rate_hz)


@dataclass(frozen=True)
class PushLayout:
    cube: np.ndarray  # the pushed cube's centre
    angle: float  # of the push direction
    squares: list[np.ndarray]  # the cube's square first
    others: list[np.ndarray]  # the other cubes


def _push_layout(rng: np.random.Generator, region: Region, other_cubes: int) -> PushLayout:
    """The pushed cube with its square 8-14 cm away and the pusher's start, all inside the
    region; then the other square and the other cubes."""
    behind = CUBE_SIZE / 2 + PUSHER_HALF_WIDTH + START_GAP
    for _ in range(100):  # about 1 in 3 draws fits even the smallest region
        cube = np.array([rng.uniform(*region.x), rng.uniform(*region.y)])
        angle = rng.uniform(-math.pi, math.pi)
        direction = np.array([math.cos(angle), math.sin(angle)])
        square = cube + rng.uniform(*PUSH_DISTANCE) * direction
        if region.contains(square) and region.contains(cube - behind * direction):
            break
    else:
        raise RuntimeError(f"no push fits the region {region}")
    # The squares are drawn, not solid: they only must not overlap each other or the cube.
    square_radius = SQUARE_SIDE / math.sqrt(2)
    (other_square,) = place_apart(
        rng, [square_radius], region.x, region.y, gap=0.01, occupied=[(square, square_radius), (cube, CUBE_RADIUS)]
    )
    # The other cubes keep clear of the path the cube and the fingers sweep, and of the squares.
    keep_out = [(cube + a * (square - cube), CUBE_RADIUS + PATH_MARGIN) for a in np.linspace(-0.5, 1.0, 8)]
    keep_out += [(xy, SQUARE_SIDE / 2) for xy in (square, other_square)]
    return PushLayout(cube, angle, [square, other_square], cube_centres(rng, region, other_cubes, occupied=keep_out))


@register_task
class Push(TabletopTask):
    name = "push"
    summary = "push the named cube onto the named square (two squares; easy: two cubes, hard: three)"
    variants = tuple(CUBES)
    needs = TaskNeeds(region=(0.14, 0.20))

    def nameable_cubes(self, variant: str) -> int:
        return CUBES[variant]

    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> PushEpisode:
        region = self.region
        colours = distinct_colours(rng, CUBES[variant] + SQUARES)
        cube_colours, square_colours = colours[:-SQUARES], colours[-SQUARES:]
        layout = sample_layout(lambda: _push_layout(rng, region, len(cube_colours) - 1))
        # The cube's face toward its square (its yaw is the push direction's, modulo 90 degrees).
        cubes = {cube_colours[0]: spawn_cube(scene, cube_colours[0], layout.cube, layout.angle + rng.uniform(-0.1, 0.1), PUSHED_FRICTION)}
        cubes |= spawn_cubes(scene, rng, cube_colours[1:], layout.others, PUSHED_FRICTION)
        squares = {colour: (xy, rng.uniform(-math.pi / 4, math.pi / 4)) for colour, xy in zip(square_colours, layout.squares)}
        for colour, (xy, yaw) in squares.items():
            spawn_marker(scene, colour, xy, yaw, (SQUARE_SIDE, SQUARE_SIDE))
        return PushEpisode(scene, robot, cubes, squares, cube=cube_colours[0], square=square_colours[0])
