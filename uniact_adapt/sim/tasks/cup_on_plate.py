"""`cup_on_plate` (bimanual AIRBOT): the right arm brings a plate to the middle of the table, and
the left arm puts a cup on it.

The two arms stand at y = +-0.25 m facing +x (the `airbot_bimanual` template); the cup starts in
the left arm's half, the plate in the right arm's, neither able to reach the other's. Both
grasp at once; the right hand sets the plate down at a meeting point near y = 0 (drawn per
episode) and withdraws, then the left hand sets the cup on the plate where the plate really
landed, correcting for how each hand really holds its object (`Grip`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial

import numpy as np

from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Primitive, Scene
from uniact_adapt.sim.tasks.base import Task, TaskEpisode, register_task
from uniact_adapt.sim.tasks.tabletop import COLOURS, released
from uniact_adapt.sim.tasks.top_down import APPROACH_SPEED, RELEASE_CLEARANCE, TRANSFER_HEIGHT, TopDownArm, follow_stages
from uniact_adapt.sim.waypoints import ExpertCommand, Waypoint

INSTRUCTION = "put the cup on the plate"
CUP = Primitive("cylinder", (0.022, 0.07), COLOURS["red"], mass=0.06)
# 6.4 cm across: the open fingers (7.2 cm apart) grasp it across its diameter.
PLATE = Primitive("cylinder", (0.032, 0.014), COLOURS["yellow"], mass=0.08)
CUP_X, CUP_Y = (0.22, 0.32), (0.18, 0.32)
PLATE_X, PLATE_Y = (0.22, 0.32), (-0.32, -0.18)
MEETING_X, MEETING_Y = (0.25, 0.30), (-0.03, 0.03)
# TCP heights: the fingertips 3.5 cm up the cup, and 8 mm above the table on the plate's rim.
CUP_GRASP_HEIGHT = 0.045
PLATE_GRASP_HEIGHT = 0.018
PLATE_CARRY_HEIGHT = 0.06  # nothing stands between the plate and the meeting point
RIGHT_REST_XY = (0.28, -0.25)  # over the right arm's own half, out of the left arm's way
ON_PLATE_RADIUS = 0.02  # of the cup's centre from the plate's
UPRIGHT_COS = 0.985  # cup axis within 10 degrees of vertical


@dataclass
class CupOnPlateEpisode(TaskEpisode):
    scene: Scene
    robot: SimRobot
    cup: int
    plate: int
    meeting_xy: np.ndarray  # where the expert sets the plate down

    instruction = INSTRUCTION

    def success(self) -> bool:
        """The cup stands upright on the plate near its centre, the plate lies on the table, and
        both hands let go of both."""
        cup_position, cup_rotation = self.scene.pose(self.cup)
        plate_position, _ = self.scene.pose(self.plate)
        centred = np.linalg.norm(cup_position[:2] - plate_position[:2]) <= ON_PLATE_RADIUS
        on = abs(cup_position[2] - (PLATE.height + CUP.height / 2)) <= 0.008
        plate_down = abs(plate_position[2] - PLATE.height / 2) < 0.005
        return bool(
            centred and on and plate_down and cup_rotation[2, 2] >= UPRIGHT_COS
            and released(self.scene, self.robot, self.cup) and released(self.scene, self.robot, self.plate)
        )

    def expert(self, kinematics: RobotKinematics, start: ExpertCommand) -> Iterator[ExpertCommand]:
        stages = [partial(stage, kinematics) for stage in (self._both_grasp, self._right_sets_plate, self._left_sets_cup)]
        yield from follow_stages(kinematics, start, self.robot.spec.control_rate_hz, stages)

    def _both_grasp(self, kinematics: RobotKinematics, command: ExpertCommand) -> list[Waypoint]:
        """Both hands grasp at once, keeping their finger yaw (cup and plate are round)."""
        left, right = TopDownArm.every(self.robot, kinematics, command)
        cup, plate = self.scene.pose(self.cup)[0][:2], self.scene.pose(self.plate)[0][:2]

        def both(cup_height, plate_height, gripper, **timing) -> Waypoint:
            return Waypoint((left.goal((*cup, cup_height), left.yaw, gripper), right.goal((*plate, plate_height), right.yaw, gripper)), **timing)

        return [
            both(TRANSFER_HEIGHT, TRANSFER_HEIGHT, 1.0),
            both(CUP_GRASP_HEIGHT, PLATE_GRASP_HEIGHT, 1.0, speed=APPROACH_SPEED),
            both(CUP_GRASP_HEIGHT, PLATE_GRASP_HEIGHT, 0.0, hold=3),
            both(TRANSFER_HEIGHT, PLATE_CARRY_HEIGHT, 0.0),
        ]

    def _right_sets_plate(self, kinematics: RobotKinematics, command: ExpertCommand) -> list[Waypoint]:
        """The right hand sets the plate down at the meeting point and withdraws."""
        _, right = TopDownArm.every(self.robot, kinematics, command)
        grip = right.grip(self.scene, self.plate)
        xy, yaw = grip.tcp_for(self.meeting_xy, grip.yaw + right.yaw)  # the plate's yaw does not matter
        release_height = RELEASE_CLEARANCE + PLATE.height / 2 - grip.height
        return [
            right.waypoint((*xy, PLATE_CARRY_HEIGHT), yaw, 0.0),
            right.waypoint((*xy, release_height), yaw, 0.0, speed=APPROACH_SPEED),
            right.waypoint((*xy, release_height), yaw, 1.0, hold=2),
            right.waypoint((*xy, TRANSFER_HEIGHT), yaw, 1.0),
            right.waypoint((*RIGHT_REST_XY, TRANSFER_HEIGHT), yaw, 1.0),
        ]

    def _left_sets_cup(self, kinematics: RobotKinematics, command: ExpertCommand) -> list[Waypoint]:
        """The left hand sets the cup on the plate where the plate landed."""
        left, _ = TopDownArm.every(self.robot, kinematics, command)
        grip = left.grip(self.scene, self.cup)
        xy, yaw = grip.tcp_for(self.scene.pose(self.plate)[0][:2], grip.yaw + left.yaw)
        release_height = PLATE.height + RELEASE_CLEARANCE + CUP.height / 2 - grip.height
        return [
            left.waypoint((*xy, TRANSFER_HEIGHT), yaw, 0.0),
            left.waypoint((*xy, release_height), yaw, 0.0, speed=APPROACH_SPEED),
            left.waypoint((*xy, release_height), yaw, 1.0, hold=2),
            left.waypoint((*xy, TRANSFER_HEIGHT), yaw, 1.0),
        ]


@register_task
class CupOnPlate(Task):
    name = "cup_on_plate"
    summary = "bimanual: the right arm brings a plate to the middle, the left arm puts a cup on it"
    variants = ("easy",)
    robots = ("airbot_bimanual",)

    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> CupOnPlateEpisode:
        cup = scene.spawn(CUP, np.array([rng.uniform(*CUP_X), rng.uniform(*CUP_Y)]))
        plate = scene.spawn(PLATE, np.array([rng.uniform(*PLATE_X), rng.uniform(*PLATE_Y)]))
        meeting = np.array([rng.uniform(*MEETING_X), rng.uniform(*MEETING_Y)])
        return CupOnPlateEpisode(scene, robot, cup, plate, meeting)
