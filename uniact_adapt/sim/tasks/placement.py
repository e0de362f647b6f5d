"""Where an arm the toolkit has never seen stands at the table: its base's height and turn, and
its home posture.

A URDF's zero posture is rarely a working one (the SO-101's stretches the arm out flat), a small
arm may not point its TCP straight down at the transfer height above its own base, and an arm
cut from a humanoid works to its side (the Talos left arm, toward its base's +y). For a one-arm
robot, `place_arm` tries base turns about the vertical (as the URDF has it, then the turn that
brings the side where the arm points its TCP down to face the table, world +x) and, for each,
base heights above the table (`BASE_HEIGHTS`, lowest first); it takes the first placement with a
top-down home, the TCP straight down at the transfer height in front of the base, from which the
descent to the grasp height works on the same branch (found by IK from many starts; of the
solutions, the one farthest from the joint limits, relative to their range, so the expert's
motions have room), and from which the arm serves a top-down object region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import Pose, RobotSpec
from uniact_adapt.sim.tasks.reach import RobotGeometry, _sampled_reach, _TopDownSolver
from uniact_adapt.sim.tasks.top_down import TRANSFER_HEIGHT

# Heights (m) of the robot's base above the table, lowest first: up to a stand for an arm that
# works below its shoulder.
BASE_HEIGHTS = (0.0, 0.03, 0.06, 0.09, 0.12, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.6)
# Random postures that tell which side of its base an arm points its TCP down on, and how far
# from straight down counts.
SIDE_SAMPLES = 4000
DOWN_WITHIN = math.radians(25)
TURN_STEP = math.radians(15)  # the base's turn is rounded to this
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


def _down_pointing_directions(spec: RobotSpec, kinematics: RobotKinematics, arm_index: int) -> list[float]:
    """The world yaws (rad) at which random postures of the arm, its base as the spec has it, hold
    the TCP pointing down (within DOWN_WITHIN), one per such posture."""
    solver = _TopDownSolver(spec, kinematics, arm_index)
    arm = solver.arm
    rng = np.random.default_rng(0)
    directions = []
    for q in rng.uniform(arm.lower, arm.upper, size=(SIDE_SAMPLES, arm.arm.dof)):
        position, rotation = arm.fk(q)
        approach = solver.base_rotation @ rotation[:, 2]
        if approach[2] < -math.cos(DOWN_WITHIN):
            offset = solver.base_rotation @ position
            directions.append(math.atan2(offset[1], offset[0]))
    return directions


def down_pointing_side(spec: RobotSpec, kinematics: RobotKinematics, arm_index: int = 0) -> float | None:
    """The direction (world yaw, rad) in which the arm, with its base as the spec has it, reaches
    with its TCP pointing down: the circular mean over random postures; None when too few do."""
    return _side_of(_down_pointing_directions(spec, kinematics, arm_index))


def _side_of(directions: list[float]) -> float | None:
    if len(directions) < SIDE_SAMPLES // 100:
        return None
    return math.atan2(float(np.mean(np.sin(directions))), float(np.mean(np.cos(directions))))


def _base_turns(spec: RobotSpec, kinematics: RobotKinematics, arm_index: int, directions: list[float] | None = None) -> list[float]:
    """Base yaws to try: the spec's, then the one that turns the arm's down-pointing side to +x."""
    given = spec.base_pose.rpy[2]
    side = _side_of(_down_pointing_directions(spec, kinematics, arm_index) if directions is None else directions)
    if side is None:
        return [given]
    turned = given + round(-side / TURN_STEP) * TURN_STEP
    return [given] if abs(math.remainder(turned - given, 2 * math.pi)) < TURN_STEP / 2 else [given, round(turned, 6)]


def place_arm(
    spec: RobotSpec, kinematics: RobotKinematics, arm_index: int = 0, region_sides: tuple[float, float] | None = None
) -> Placement | None:
    """The base pose (turned only when it must be, raised from the table as little as needed) and
    home of a one-arm robot; None when no turn and height in `BASE_HEIGHTS` give a top-down home
    from which the arm serves an object region, with at least `region_sides` (m, the shorter
    first, either way round) where given."""
    directions = _down_pointing_directions(spec, kinematics, arm_index)
    if not directions:
        # Not one of SIDE_SAMPLES random postures points the TCP down: an arm (or a TCP frame) that
        # cannot, for which the IK search below would run to its end on every start.
        return None
    x, y, _ = spec.base_pose.xyz
    roll, pitch, _ = spec.base_pose.rpy
    for yaw in _base_turns(spec, kinematics, arm_index, directions):
        for height in BASE_HEIGHTS:
            pose = spec.base_pose.model_copy(update={"xyz": [x, y, height], "rpy": [roll, pitch, yaw]})
            placed = spec.model_copy(update={"base_pose": pose})
            home = top_down_home(placed, kinematics, arm_index)
            if home is None:
                continue
            arms = list(placed.arms)
            arms[arm_index] = arms[arm_index].model_copy(update={"home": [float(v) for v in home]})
            homed = placed.model_copy(update={"arms": arms})
            region = RobotGeometry(homed, kinematics.with_spec(homed)).region(arm_index)
            if region is not None and (region_sides is None or region.holds(region_sides)):
                return Placement(pose, home)
    return None
