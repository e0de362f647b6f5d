"""`cup_on_plate` (bimanual AIRBOT): the right arm brings a plate to the middle of the table, and
the left arm puts a cup on it.

The two arms stand at y = +-0.25 m facing +x (the `airbot_bimanual` template); the cup starts in
the left arm's half, the plate in the right arm's, neither able to reach the other's. Both
grasp at once; the right hand sets the plate down at a meeting point near y = 0 (drawn per
episode) and withdraws, then the left hand sets the cup on the plate where the plate really
landed, correcting for how each hand really holds its object (`Grip`). The variants differ in the plate.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial

import numpy as np

from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Primitive, Scene
from uniact_adapt.sim.tasks.base import Task, TaskEpisode, TaskNeeds, register_task
from uniact_adapt.sim.tasks.tabletop import COLOURS, rectangle_corners, released
from uniact_adapt.sim.tasks.top_down import APPROACH_SPEED, RELEASE_CLEARANCE, TRANSFER_HEIGHT, TopDownArm, follow_stages
from uniact_adapt.sim.waypoints import ExpertCommand, Waypoint

INSTRUCTION = "put the cup on the plate"
CUP = Primitive("cylinder", (0.022, 0.07), COLOURS["red"], mass=0.06)


@dataclass(frozen=True)
class PlateShape:
    primitive: Primitive
    grasp_height: float  # of the TCP (the fingertips reach 1 cm below it)


# Per variant; the open fingers (7.2 cm apart) grasp the plate across its diameter. `easy`: 6.4 cm
# across and 1.4 cm thick, the fingertips 8 mm above the table, so that a grasp 8 mm too high
# slips off. `thick`: 5.6 cm across and 2.4 cm thick, the fingertips 12 mm down its rim, so that
# one 8 mm too high still holds (learned grasps close up to 1 cm high: research/log.md, bimanual ACT).
PLATES = {
    "easy": PlateShape(Primitive("cylinder", (0.032, 0.014), COLOURS["yellow"], mass=0.08), grasp_height=0.018),
    "thick": PlateShape(Primitive("cylinder", (0.028, 0.024), COLOURS["yellow"], mass=0.08), grasp_height=0.022),
}
CUP_X, CUP_Y = (0.22, 0.32), (0.18, 0.32)
PLATE_X, PLATE_Y = (0.22, 0.32), (-0.32, -0.18)
MEETING_X, MEETING_Y = (0.25, 0.30), (-0.03, 0.03)
CUP_GRASP_HEIGHT = 0.045  # of the TCP: the fingertips 3.5 cm up the cup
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
    plate_shape: PlateShape

    instruction = INSTRUCTION

    def object_centres(self) -> list[np.ndarray]:
        return [self.scene.pose(body)[0] for body in (self.cup, self.plate)]

    def success(self) -> bool:
        """The cup stands upright on the plate near its centre, the plate lies on the table, and
        both hands let go of both."""
        cup_position, cup_rotation = self.scene.pose(self.cup)
        plate_position, _ = self.scene.pose(self.plate)
        plate_height = self.plate_shape.primitive.height
        centred = np.linalg.norm(cup_position[:2] - plate_position[:2]) <= ON_PLATE_RADIUS
        on = abs(cup_position[2] - (plate_height + CUP.height / 2)) <= 0.008
        plate_down = abs(plate_position[2] - plate_height / 2) < 0.005
        return bool(
            centred
            and on
            and plate_down
            and cup_rotation[2, 2] >= UPRIGHT_COS
            and released(self.scene, self.robot, self.cup)
            and released(self.scene, self.robot, self.plate)
        )

    def expert(self, kinematics: RobotKinematics, start: ExpertCommand) -> Iterator[ExpertCommand]:
        stages = [partial(stage, kinematics) for stage in (self._both_grasp, self._right_sets_plate, self._left_sets_cup)]
        yield from follow_stages(kinematics, start, self.robot.spec.control_rate_hz, stages)

    def _both_grasp(self, kinematics: RobotKinematics, command: ExpertCommand) -> list[Waypoint]:
        """Both hands grasp at once, keeping their finger yaw (cup and plate are round)."""
        left, right = TopDownArm.every(self.robot, kinematics, command)
        cup, plate = self.scene.pose(self.cup)[0][:2], self.scene.pose(self.plate)[0][:2]

        def both(cup_height, plate_height, gripper, **timing) -> Waypoint:
            return Waypoint(
                (left.goal((*cup, cup_height), left.yaw, gripper), right.goal((*plate, plate_height), right.yaw, gripper)), **timing
            )

        return [
            both(TRANSFER_HEIGHT, TRANSFER_HEIGHT, 1.0),
            both(CUP_GRASP_HEIGHT, self.plate_shape.grasp_height, 1.0, speed=APPROACH_SPEED),
            both(CUP_GRASP_HEIGHT, self.plate_shape.grasp_height, 0.0, hold=3),
            both(TRANSFER_HEIGHT, PLATE_CARRY_HEIGHT, 0.0),
        ]

    def _right_sets_plate(self, kinematics: RobotKinematics, command: ExpertCommand) -> list[Waypoint]:
        """The right hand sets the plate down at the meeting point and withdraws."""
        _, right = TopDownArm.every(self.robot, kinematics, command)
        grip = right.grip(self.scene, self.plate)
        xy, yaw = grip.tcp_for(self.meeting_xy, grip.yaw + right.yaw)  # the plate's yaw does not matter
        release_height = RELEASE_CLEARANCE + self.plate_shape.primitive.height / 2 - grip.height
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
        release_height = self.plate_shape.primitive.height + RELEASE_CLEARANCE + CUP.height / 2 - grip.height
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
    variants = tuple(PLATES)
    # Left (first) arm: the cup and the meeting point; right arm: the plate, the meeting point, its rest.
    needs = TaskNeeds(
        arms=2,
        opening=2 * max(p.primitive.size[0] for p in PLATES.values()) + 0.006,
        places=(
            (*rectangle_corners(CUP_X, CUP_Y), *rectangle_corners(MEETING_X, MEETING_Y)),
            (*rectangle_corners(PLATE_X, PLATE_Y), *rectangle_corners(MEETING_X, MEETING_Y), RIGHT_REST_XY),
        ),
    )

    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> CupOnPlateEpisode:
        cup = scene.spawn(CUP, np.array([rng.uniform(*CUP_X), rng.uniform(*CUP_Y)]))
        shape = PLATES[variant]
        plate = scene.spawn(shape.primitive, np.array([rng.uniform(*PLATE_X), rng.uniform(*PLATE_Y)]))
        meeting = np.array([rng.uniform(*MEETING_X), rng.uniform(*MEETING_Y)])
        return CupOnPlateEpisode(scene, robot, cup, plate, meeting, shape)
