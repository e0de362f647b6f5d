"""Scripted experts as TCP waypoints: smooth straight-line segments solved by warm-started IK.

An expert works in commanded joint space: every control tick it yields the joint targets (all
arms, concatenated) and gripper openings it wants, so what a dataset records as the commanded
trajectory is exact and relabelling it into another interface is exact too. IK is warm-started
from the previous tick's solution, which keeps a 6-DoF arm on one branch.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from uniact_adapt.robot.kinematics import RobotKinematics

# Defaults chosen so that an AIRBOT-sized arm stays well inside its joint speed caps.
TRANSLATION_SPEED = 0.12  # m/s
ROTATION_SPEED = 1.2  # rad/s
GRIPPER_SPEED = 2.5  # full strokes per second


@dataclass(frozen=True)
class ExpertCommand:
    """What an expert asks for on one control tick."""

    q: np.ndarray  # arm joint targets, arms concatenated in spec order
    gripper: np.ndarray  # one opening in [0, 1] per arm


@dataclass(frozen=True)
class ArmGoal:
    """Where one arm's TCP goes, in the arm's base frame, and its gripper opening on arrival."""

    position: np.ndarray
    rotation: np.ndarray
    gripper: float


@dataclass(frozen=True)
class Waypoint:
    """One segment: every arm moves to its goal (None: stays) in the same number of ticks."""

    goals: tuple[ArmGoal | None, ...]
    speed: float = TRANSLATION_SPEED
    # Extra ticks at the goal, e.g. for the fingers to close on an object before lifting.
    hold: int = 0


def top_down_rotation(finger_yaw: float) -> np.ndarray:
    """TCP rotation pointing straight down (z = -world z) with the finger axis x at `finger_yaw`."""
    c, s = math.cos(finger_yaw), math.sin(finger_yaw)
    x, z = np.array([c, s, 0.0]), np.array([0.0, 0.0, -1.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


def finger_yaw(rotation: np.ndarray) -> float:
    """The yaw of a TCP rotation's finger axis (x) in the horizontal plane."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def nearest_symmetric_yaw(yaw: float, reference: float, period: float) -> float:
    """The angle equivalent to `yaw` modulo `period` that is closest to `reference` (an object
    with n-fold symmetry can be grasped at any of its equivalent yaws; pick the shortest turn)."""
    return yaw + period * round((reference - yaw) / period)


def _ease(alpha: float) -> float:
    """Smooth start and stop (zero velocity at both ends): held objects do not get jerked."""
    return 0.5 - 0.5 * math.cos(math.pi * alpha)


def follow_waypoints(
    kinematics: RobotKinematics,
    start: ExpertCommand,
    waypoints: list[Waypoint],
    rate_hz: float,
) -> Iterator[ExpertCommand]:
    """Yield one command per control tick that moves through the waypoints in order."""
    arms = kinematics.arms
    offsets = np.cumsum([0] + [arm.arm.dof for arm in arms])
    q = np.asarray(start.q, dtype=float).copy()
    gripper = np.asarray(start.gripper, dtype=float).copy()
    poses = [arm.fk(q[offsets[a] : offsets[a + 1]]) for a, arm in enumerate(arms)]
    for waypoint in waypoints:
        if len(waypoint.goals) != len(arms):
            raise ValueError(f"a waypoint has {len(waypoint.goals)} arm goals for a robot with {len(arms)} arms")
        goals = [goal or ArmGoal(poses[a][0], poses[a][1], float(gripper[a])) for a, goal in enumerate(waypoint.goals)]
        ticks = 1
        for (position, rotation), goal, opening in zip(poses, goals, gripper):
            distance = float(np.linalg.norm(goal.position - position))
            angle = float(np.linalg.norm(pin.log3(goal.rotation @ rotation.T)))
            seconds = max(distance / waypoint.speed, angle / ROTATION_SPEED, abs(goal.gripper - opening) / GRIPPER_SPEED)
            ticks = max(ticks, math.ceil(seconds * rate_hz))
        turns = [pin.log3(goal.rotation @ rotation.T) for (_, rotation), goal in zip(poses, goals)]
        start_gripper = gripper.copy()
        for tick in range(1, ticks + waypoint.hold + 1):
            alpha = _ease(min(tick / ticks, 1.0))
            for a, ((position, rotation), goal, turn) in enumerate(zip(poses, goals, turns)):
                target_position = position + alpha * (goal.position - position)
                target_rotation = pin.exp3(alpha * turn) @ rotation
                joints = slice(offsets[a], offsets[a + 1])
                q[joints] = arms[a].ik(target_position, target_rotation, q[joints]).q
                gripper[a] = start_gripper[a] + alpha * (goal.gripper - start_gripper[a])
            yield ExpertCommand(q=q.copy(), gripper=gripper.copy())
        poses = [(goal.position, goal.rotation) for goal in goals]
