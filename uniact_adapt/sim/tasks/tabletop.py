"""The tabletop scene of the multi-robot and bimanual tasks: where each arm works, coloured cubes,
trays and drawn markers, layouts, and the checks a success test is made of.

Objects live in world coordinates, the table top is z = 0. A task's objects stand in the arm's
object region (`Region`, world x/y of object centres): task.yaml's `object_region` where set
(the templates keep the regions they were measured with), else what `reach.top_down_reach`
computes from the arm's geometry. `tests/test_tasks_multi.py` re-checks every template region's
corners with the expert's paths.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Primitive, Scene, p, place_apart
from uniact_adapt.sim.tasks.base import Task

# Named so an instruction can say them; far apart in hue, so they stay distinct at 128 x 128.
COLOURS = {
    "red": (0.85, 0.12, 0.1, 1.0),
    "green": (0.15, 0.65, 0.2, 1.0),
    "blue": (0.1, 0.3, 0.85, 1.0),
    "yellow": (0.95, 0.8, 0.1, 1.0),
    "purple": (0.55, 0.25, 0.75, 1.0),
    "cyan": (0.1, 0.75, 0.8, 1.0),
}

CUBE_SIZE = 0.03
CUBE_MASS = 0.05
CUBE_RADIUS = math.sqrt(2) * CUBE_SIZE / 2  # holds the footprint at any yaw
GRASP_FRICTION = Primitive.lateral_friction  # high enough for the fingers to hold a cube
# Open fingers reach about 5 cm from a grasped cube's centre whatever the yaw: other objects keep
# at least this far from a cube the expert may grasp.
FINGER_REACH = 0.055
# Cubes placed with this radius apart are each outside the others' finger reach.
CUBE_SPACING = (FINGER_REACH + CUBE_RADIUS) / 2

# Whole layouts drawn before a crowded region counts as too small (a draw fails rarely even in
# the smallest regions: about 1 in 10 for the Z1's hard variants).
LAYOUT_TRIES = 50
# An object moving slower than this (m/s) counts as at rest.
AT_REST_SPEED = 0.05


T = TypeVar("T")


@dataclass(frozen=True)
class Region:
    """A rectangle of the table in world coordinates (m)."""

    x: tuple[float, float]
    y: tuple[float, float]

    def contains(self, xy) -> bool:
        return bool(self.x[0] <= xy[0] <= self.x[1] and self.y[0] <= xy[1] <= self.y[1])

    def holds(self, sides: tuple[float, float]) -> bool:
        """Whether a rectangle with these sides (the shorter first) fits, either way round."""
        short, long = sorted((self.x[1] - self.x[0], self.y[1] - self.y[0]))
        return short >= sides[0] - 1e-9 and long >= sides[1] - 1e-9


# A cube is gripped across two faces: the fingers open this much wider than it.
CUBE_GRIP_OPENING = CUBE_SIZE + 0.006


class TabletopTask(Task):
    """A task for one arm with a gripper, its objects in the arm's top-down object region."""


def spawn_cube(scene: Scene, colour: str, xy: np.ndarray, yaw: float, friction: float = GRASP_FRICTION) -> int:
    return scene.spawn(Primitive("box", (CUBE_SIZE,) * 3, COLOURS[colour], mass=CUBE_MASS, lateral_friction=friction), xy, yaw=yaw)


def cube_centres(
    rng: np.random.Generator,
    region: Region,
    count: int,
    occupied: list[tuple[np.ndarray, float]] = (),
) -> list[np.ndarray]:
    """Centres for cubes in the region, each graspable without touching the others, clear of the
    `occupied` circles (centre, radius)."""
    return place_apart(rng, [CUBE_SPACING] * count, region.x, region.y, gap=0.005, occupied=occupied)


def spawn_cubes(
    scene: Scene,
    rng: np.random.Generator,
    colours: list[str],
    centres: list[np.ndarray],
    friction: float = GRASP_FRICTION,
) -> dict[str, int]:
    """One cube per colour at its centre, at a random yaw; colour -> body."""
    return {colour: spawn_cube(scene, colour, xy, rng.uniform(-math.pi / 4, math.pi / 4), friction) for colour, xy in zip(colours, centres)}


def sample_layout(sample: Callable[[], T], tries: int = LAYOUT_TRIES) -> T:
    """Object centres from `sample` (which places them one by one), drawn again from the start when
    an early placement left no room for a later one: a crowded region then costs retries, not a
    failed episode."""
    for _ in range(tries):
        try:
            return sample()
        except RuntimeError:
            continue
    raise RuntimeError(f"no layout found in {tries} tries: the region is too small for the objects")


def spawn_marker(scene: Scene, colour: str, xy: np.ndarray, yaw: float, size: tuple[float, float]) -> int:
    """A flat coloured rectangle (x, y sides in its own frame) drawn on the table: seen, but
    nothing collides with it."""
    half = [size[0] / 2, size[1] / 2, 0.0005]
    visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(COLOURS[colour]), physicsClientId=scene.client)
    return p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=-1,
        baseVisualShapeIndex=visual,
        basePosition=[float(xy[0]), float(xy[1]), half[2]],
        baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]),
        physicsClientId=scene.client,
    )


@dataclass(frozen=True)
class Tray:
    """A square open tray fixed to the table: a floor and four rims, all lower than the fingertips
    of a grasp (1.2 cm), so that a cube next to a tray can be grasped without touching it."""

    # Inside width (m): a 3 cm cube fits at any yaw with 1 cm to spare around it.
    inner: float = 0.065
    floor: float = 0.002
    rim_height: float = 0.006  # above the floor
    wall: float = 0.005

    @property
    def top(self) -> float:
        return self.floor + self.rim_height

    @property
    def footprint_radius(self) -> float:
        return math.sqrt(2) * (self.inner / 2 + self.wall)

    def spawn(self, scene: Scene, colour: str, xy: np.ndarray, yaw: float) -> int:
        outer = self.inner + 2 * self.wall
        offset = (self.inner + self.wall) / 2
        boxes = [((outer / 2, outer / 2, self.floor / 2), (0.0, 0.0, self.floor / 2))]  # (half extents, centre)
        rim = self.floor + self.rim_height / 2
        for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            half = (self.wall / 2, outer / 2, self.rim_height / 2) if sx else (outer / 2, self.wall / 2, self.rim_height / 2)
            boxes.append((half, (sx * offset, sy * offset, rim)))
        halves, centres = [list(h) for h, _ in boxes], [list(c) for _, c in boxes]
        client = scene.client
        collision = p.createCollisionShapeArray(
            [p.GEOM_BOX] * 5, halfExtents=halves, collisionFramePositions=centres, physicsClientId=client
        )
        visual = p.createVisualShapeArray(
            [p.GEOM_BOX] * 5,
            halfExtents=halves,
            visualFramePositions=centres,
            rgbaColors=[list(COLOURS[colour])] * 5,
            physicsClientId=client,
        )
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=visual,
            basePosition=[float(xy[0]), float(xy[1]), 0.0],
            baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]),
            physicsClientId=client,
        )
        p.changeDynamics(body, -1, lateralFriction=1.0, physicsClientId=client)
        return body

    def holds(self, scene: Scene, tray: int, body: int, height: float = CUBE_SIZE) -> bool:
        """Whether a body of this height rests on the tray's floor, inside the rims."""
        tray_position, tray_rotation = scene.pose(tray)
        local = tray_rotation.T @ (scene.pose(body)[0] - tray_position)
        inside = abs(local[0]) <= self.inner / 2 and abs(local[1]) <= self.inner / 2
        return bool(inside and abs(local[2] - (self.floor + height / 2)) < 0.005)


def at_rest(scene: Scene, body: int) -> bool:
    return float(np.linalg.norm(p.getBaseVelocity(body, physicsClientId=scene.client)[0])) < AT_REST_SPEED


def released(scene: Scene, robot: SimRobot, body: int) -> bool:
    """Let go of: at rest, touching no link of the robot, every gripper open."""
    return at_rest(scene, body) and not robot.touches(body) and bool(np.all(robot.gripper_openings() > 0.5))


def on_table(scene: Scene, body: int, height: float = CUBE_SIZE) -> bool:
    """Whether a body of this height stands on the table top (its centre within 5 mm of h/2)."""
    return abs(scene.pose(body)[0][2] - height / 2) < 0.005


def distinct_colours(rng: np.random.Generator, count: int) -> list[str]:
    return [str(c) for c in rng.choice(list(COLOURS), size=count, replace=False)]


def rotation_2d(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def rectangle_corners(x: tuple[float, float], y: tuple[float, float]) -> tuple[tuple[float, float], ...]:
    """The four corners of the table rectangle x by y (world ranges)."""
    return tuple((cx, cy) for cx in x for cy in y)


def in_rectangle(xy, centre, yaw: float, size: tuple[float, float]) -> bool:
    """Whether a point of the table lies in a rectangle (sides along its own x, y) turned by yaw."""
    local = rotation_2d(-yaw) @ (np.asarray(xy, dtype=float)[:2] - np.asarray(centre, dtype=float))
    return bool(abs(local[0]) <= size[0] / 2 and abs(local[1]) <= size[1] / 2)
