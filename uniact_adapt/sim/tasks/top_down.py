"""Top-down motions of parallel-gripper arms over the table, shared by the tabletop task experts.

Every template's TCP frame has z along the approach direction, at the fingertip centre about
1 cm above the fingertips (the Panda's own `panda_grasptarget` is 1.1 cm above them), and x along
the finger opening axis except the Panda's (y): cube grasps, by the cube's 90-degree symmetry,
do not notice. Goals are given in world coordinates; `TopDownArm` expresses them in the arm's
base frame, where IK works, and builds pick and place motions from them. `Grip` measures how a
hand really holds an object, and `follow_stages` plans an expert stage by stage, so a later
stage can use it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Scene
from uniact_adapt.sim.tasks.tabletop import CUBE_SIZE, rotation_2d
from uniact_adapt.sim.waypoints import (
    TRANSLATION_SPEED,
    ArmGoal,
    ExpertCommand,
    Waypoint,
    finger_yaw,
    follow_waypoints,
    nearest_symmetric_yaw,
    top_down_rotation,
)

TRANSFER_HEIGHT = 0.12  # TCP height of pre-grasp, lift and transfer (the AIRBOT reaches 0.11-0.13 m)
# The TCP 2.2 cm above the table keeps the fingertips 1.2 cm clear of it and holds a 3 cm cube
# 0.7 cm below the TCP.
GRASP_HEIGHT = 0.022
CUBE_BELOW_TCP = GRASP_HEIGHT - CUBE_SIZE / 2
APPROACH_SPEED = 0.08  # m/s on the final descents and the first centimetres of a lift
RELEASE_CLEARANCE = 0.004  # a placed object is released this far above its support


class TopDownArm:
    """One arm's top-down TCP goals, given in world coordinates, and the motions built from them.

    Every waypoint moves this arm only (the others hold), so a bimanual expert can sequence two
    arms' motions or build simultaneous ones from `goal`.
    """

    def __init__(self, robot: SimRobot, kinematics: RobotKinematics, start: ExpertCommand, arm_index: int = 0):
        self.arm_index = arm_index
        self.arm_count = len(kinematics.arms)
        arm = kinematics.arms[arm_index]
        self.base_position, self.base_rotation = robot.frame_pose(arm.arm.base_frame)
        offset = sum(a.arm.dof for a in kinematics.arms[:arm_index])
        position, rotation = arm.fk(np.asarray(start.q)[offset : offset + arm.arm.dof])
        # The commanded TCP in the world, and its finger yaw: grasps turn as little as an
        # object's symmetry allows.
        self.tcp_position = self.base_position + self.base_rotation @ position
        self.yaw = finger_yaw(self.base_rotation @ rotation)

    @classmethod
    def every(cls, robot: SimRobot, kinematics: RobotKinematics, start: ExpertCommand) -> list[TopDownArm]:
        """One per arm of the robot, in spec order."""
        return [cls(robot, kinematics, start, a) for a in range(len(kinematics.arms))]

    def goal(self, xyz, yaw: float, gripper: float) -> ArmGoal:
        world = np.asarray(xyz, dtype=float)
        return ArmGoal(
            self.base_rotation.T @ (world - self.base_position),
            self.base_rotation.T @ top_down_rotation(yaw),
            gripper,
        )

    def waypoint(self, xyz, yaw: float, gripper: float, speed: float = TRANSLATION_SPEED, hold: int = 0) -> Waypoint:
        goals = [None] * self.arm_count
        goals[self.arm_index] = self.goal(xyz, yaw, gripper)
        return Waypoint(tuple(goals), speed=speed, hold=hold)

    def grasp_yaw(self, object_yaw: float, period: float = math.pi / 2) -> float:
        """The finger yaw closest to the arm's own that grips an object with this symmetry period."""
        return nearest_symmetric_yaw(object_yaw, self.yaw, period)

    def pick(self, xy, yaw: float, grasp_height: float = GRASP_HEIGHT, lift_height: float = TRANSFER_HEIGHT) -> list[Waypoint]:
        """Above the object, down with open fingers, close, lift."""
        x, y = float(xy[0]), float(xy[1])
        return [
            self.waypoint((x, y, lift_height), yaw, 1.0),
            self.waypoint((x, y, grasp_height), yaw, 1.0, speed=APPROACH_SPEED),
            self.waypoint((x, y, grasp_height), yaw, 0.0, hold=3),
            self.waypoint((x, y, lift_height), yaw, 0.0),
        ]

    def place(self, xy, yaw: float, release_height: float, opening: float = 1.0, retreat_height: float = TRANSFER_HEIGHT) -> list[Waypoint]:
        """Carry the held object over xy, down to the TCP height `release_height`, open, retreat up."""
        x, y = float(xy[0]), float(xy[1])
        return [
            self.waypoint((x, y, retreat_height), yaw, 0.0),
            self.waypoint((x, y, release_height), yaw, 0.0, speed=APPROACH_SPEED),
            self.waypoint((x, y, release_height), yaw, opening, hold=2),
            self.waypoint((x, y, retreat_height), yaw, opening),
        ]

    def grip(self, scene: Scene, body: int) -> Grip:
        """How this arm's commanded TCP holds a body now (measure it after the fingers closed)."""
        position, rotation = scene.pose(body)
        return Grip(
            offset=rotation_2d(-self.yaw) @ (position[:2] - self.tcp_position[:2]),
            height=float(position[2] - self.tcp_position[2]),
            yaw=finger_yaw(rotation) - self.yaw,
        )


@dataclass(frozen=True)
class Grip:
    """A held object's centre and yaw relative to the TCP, in the TCP's top-down frame: where a
    grasp really left the object (fingers centre it only across, and a held object may slide).
    Putting the object at a pose then means putting the TCP where this grip puts it there."""

    offset: np.ndarray  # object centre minus TCP (x, y), in axes turned by the TCP's finger yaw
    height: float  # object centre minus TCP, vertically
    yaw: float  # object yaw minus TCP finger yaw

    def tcp_for(self, object_xy, object_yaw: float) -> tuple[np.ndarray, float]:
        """TCP (x, y) and finger yaw that put the held object's centre at object_xy with this yaw."""
        yaw = object_yaw - self.yaw
        return np.asarray(object_xy, dtype=float) - rotation_2d(yaw) @ self.offset, yaw


def follow_stages(
    kinematics: RobotKinematics,
    start: ExpertCommand,
    rate_hz: float,
    stages: list[Callable[[ExpertCommand], list[Waypoint]]],
) -> Iterator[ExpertCommand]:
    """Follow waypoints planned one stage at a time: a stage is planned (from the command in
    force) only once the commands before it were executed, so it can use where objects are now,
    e.g. how a hand really holds what it picked up."""
    command = start
    for plan in stages:
        for step in follow_waypoints(kinematics, command, plan(command), rate_hz):
            yield step
            command = step
