"""Where an arm the toolkit has never seen stands at the table: its base height and home posture.

A URDF's zero posture is rarely a working one (the SO-101's stretches the arm out flat), and a
small arm may not point its TCP straight down at the transfer height above its own base. For a
one-arm robot, `place_arm` tries base heights above the table (`BASE_HEIGHTS`, lowest first) and
takes the first at which the arm has a top-down home: the TCP straight down at the transfer
height in front of the base (world +x), from which the descent to the grasp height works on the
same branch, found by IK from many starts; of the solutions, the one farthest from the joint
limits (relative to their range), so the expert's motions have room.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import Pose, RobotSpec
from uniact_adapt.sim.tasks.reach import _sampled_reach, _TopDownSolver
from uniact_adapt.sim.tasks.top_down import TRANSFER_HEIGHT

# Heights (m) of the robot's base above the table, lowest first.
BASE_HEIGHTS = (0.0, 0.03, 0.06, 0.09, 0.12, 0.15, 0.2, 0.25)
# Where the home is looked for: fractions of the arm's horizontal reach in front of the base,
# nearest the middle first, and finger yaws (across the arm, then along it).
HOME_REACH_FRACTIONS = (0.5, 0.4, 0.6, 0.3)
HOME_YAWS = (math.pi / 2, 0.0)
HOME_SEEDS = 20
# A home must keep every joint this far (a fraction of its range) from its limits: the expert
# turns the fingers 45 degrees either way and moves over the region from there.
HOME_MIN_MARGIN = 0.05


@dataclass(frozen=True)
class Placement:
    base_pose: Pose
    home: np.ndarray


def top_down_home(spec: RobotSpec, kinematics: RobotKinematics, arm_index: int = 0) -> np.ndarray | None:
    """A posture with the TCP straight down at the transfer height in front of the base, from which
    the descent to the grasp height works on the same branch; None when there is none."""
    solver = _TopDownSolver(spec, kinematics, arm_index)
    arm = solver.arm
    rng = np.random.default_rng(0)
    seeds = [np.clip(np.zeros(arm.arm.dof), arm.lower, arm.upper), (arm.lower + arm.upper) / 2]
    seeds += list(rng.uniform(arm.lower, arm.upper, size=(HOME_SEEDS, arm.arm.dof)))
    reach = _sampled_reach(solver)
    for fraction in HOME_REACH_FRACTIONS:
        xy = solver.base_position[:2] + np.array([fraction * reach, 0.0])  # in front: world +x
        solutions = []
        for yaw in HOME_YAWS:
            for seed in seeds:
                q = solver.solve(xy, TRANSFER_HEIGHT, yaw, seed)
                if q is not None and solver.descend(xy, yaw, q) is not None:
                    solutions.append(q)
        span = arm.upper - arm.lower
        margins = [float(np.min(np.minimum(q - arm.lower, arm.upper - q) / span)) for q in solutions]
        if margins and max(margins) >= HOME_MIN_MARGIN:
            return solutions[int(np.argmax(margins))]
    return None


def place_arm(spec: RobotSpec, kinematics: RobotKinematics, arm_index: int = 0) -> Placement | None:
    """The base pose (raised from the table as little as needed) and home of a one-arm robot;
    None when no height in `BASE_HEIGHTS` gives a top-down home."""
    for height in BASE_HEIGHTS:
        pose = spec.base_pose.model_copy(update={"xyz": [*spec.base_pose.xyz[:2], height]})
        home = top_down_home(spec.model_copy(update={"base_pose": pose}), kinematics, arm_index)
        if home is not None:
            return Placement(pose, home)
    return None
