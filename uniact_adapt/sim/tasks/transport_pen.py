"""`transport_pen` (bimanual AIRBOT): the left arm picks up a pen, hands it to the right arm over
the middle of the table, and the right arm lays it in the green zone.

The two arms stand at y = +-0.25 m facing +x (the `airbot_bimanual` template). The pen is a
16 cm square rod lying in the left arm's half (its long axis within 17 degrees of the y axis);
the zone, a 9 x 22 cm rectangle, lies in the right arm's half. The pen is held 4 cm from its
centre by each hand: the left at its +y end, the right at its -y end, so at the handover (the
pen along y, centre at x = 0.27, y = 0) the grippers are 8 cm apart.

The expert is planned in three stages, each when the previous one has been executed: the left
hand brings the pen; the right hand closes on the pen where it really is (it sags and slides a
little in the left hand) and the left lets go; the right hand lays it in the zone, correcting
for how it really holds it (`Grip`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial

import numpy as np

from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Primitive, Scene
from uniact_adapt.sim.tasks.base import Task, TaskEpisode, TaskNeeds, register_task
from uniact_adapt.sim.tasks.tabletop import COLOURS, in_rectangle, rectangle_corners, released, spawn_marker
from uniact_adapt.sim.tasks.top_down import APPROACH_SPEED, RELEASE_CLEARANCE, TRANSFER_HEIGHT, TopDownArm, follow_stages
from uniact_adapt.sim.waypoints import ExpertCommand, Waypoint, finger_yaw, nearest_symmetric_yaw

INSTRUCTION = "hand the pen to the right arm and put it in the green zone"
PEN = Primitive("box", (0.018, 0.16, 0.018), COLOURS["blue"], mass=0.03)  # long axis: its local y
PEN_X, PEN_Y, PEN_YAW = (0.22, 0.32), (0.20, 0.30), 0.3
ZONE_SIZE = (0.09, 0.22)  # across, along the pen
ZONE_X, ZONE_Y, ZONE_YAW = (0.22, 0.32), (-0.30, -0.20), 0.3
HOLD_OFFSET = 0.04  # each hand's grasp, from the pen's centre along it
# TCP 1.8 cm above the table: the fingertips 8 mm above it, on the rod's upper half.
PEN_GRASP_HEIGHT = 0.018
PEN_BELOW_TCP = PEN_GRASP_HEIGHT - PEN.height / 2
HANDOVER_XY = (0.27, 0.0)  # the pen's centre
HANDOVER_HEIGHT = 0.08  # TCP
LEFT_REST_XY = (0.28, 0.25)  # over the left arm's own half, out of the right arm's way


def _along(yaw: float) -> np.ndarray:
    """The long axis (local y) of a pen at this yaw, in the world."""
    return np.array([-math.sin(yaw), math.cos(yaw)])


@dataclass
class TransportPenEpisode(TaskEpisode):
    scene: Scene
    robot: SimRobot
    pen: int
    zone_xy: np.ndarray
    zone_yaw: float

    instruction = INSTRUCTION

    def object_centres(self) -> list[np.ndarray]:
        return [self.scene.pose(self.pen)[0], np.array([*self.zone_xy, 0.0])]

    def success(self) -> bool:
        """The pen's centre is in the zone, the pen lies on the table, and both hands let go."""
        position, _ = self.scene.pose(self.pen)
        lying = abs(position[2] - PEN.height / 2) < 0.005
        return bool(in_rectangle(position, self.zone_xy, self.zone_yaw, ZONE_SIZE) and lying and released(self.scene, self.robot, self.pen))

    def expert(self, kinematics: RobotKinematics, start: ExpertCommand) -> Iterator[ExpertCommand]:
        stages = [partial(stage, kinematics) for stage in (self._left_brings, self._right_takes, self._right_places)]
        yield from follow_stages(kinematics, start, self.robot.spec.control_rate_hz, stages)

    def _left_brings(self, kinematics: RobotKinematics, command: ExpertCommand) -> list[Waypoint]:
        """The left hand picks the pen at its +y end and holds it along y over the handover point;
        the right hand waits above."""
        left, right = TopDownArm.every(self.robot, kinematics, command)
        pen_position, pen_rotation = self.scene.pose(self.pen)
        pen_yaw = finger_yaw(pen_rotation)
        # Fingers across the pen: the finger axis is the pen's local x (a half turn is the same grasp).
        grasp_yaw = left.grasp_yaw(pen_yaw, period=math.pi)
        handover_yaw = grasp_yaw - pen_yaw  # the held pen turns with the hand, to lie along y
        grasp = pen_position[:2] + HOLD_OFFSET * _along(pen_yaw)
        left_hand = np.array(HANDOVER_XY) + HOLD_OFFSET * _along(0.0)
        right_hand = np.array(HANDOVER_XY) - HOLD_OFFSET * _along(0.0)
        right_yaw = right.grasp_yaw(0.0, period=math.pi)
        return [
            Waypoint((left.goal((*grasp, TRANSFER_HEIGHT), grasp_yaw, 1.0), right.goal((*right_hand, TRANSFER_HEIGHT), right_yaw, 1.0))),
            left.waypoint((*grasp, PEN_GRASP_HEIGHT), grasp_yaw, 1.0, speed=APPROACH_SPEED),
            left.waypoint((*grasp, PEN_GRASP_HEIGHT), grasp_yaw, 0.0, hold=3),
            left.waypoint((*grasp, TRANSFER_HEIGHT), grasp_yaw, 0.0),
            left.waypoint((*left_hand, HANDOVER_HEIGHT), handover_yaw, 0.0, hold=2),
        ]

    def _right_takes(self, kinematics: RobotKinematics, command: ExpertCommand) -> list[Waypoint]:
        """The right hand closes on the pen's -y end where the pen really is (it sags and slides
        a little in the left hand); then the left hand lets go and rises."""
        left, right = TopDownArm.every(self.robot, kinematics, command)
        pen_position, pen_rotation = self.scene.pose(self.pen)
        end = pen_position + pen_rotation @ np.array([0.0, -HOLD_OFFSET, 0.0])
        yaw = right.grasp_yaw(finger_yaw(pen_rotation), period=math.pi)
        tcp = (end[0], end[1], end[2] + PEN_BELOW_TCP)
        return [
            right.waypoint((end[0], end[1], right.tcp_position[2]), yaw, 1.0),
            right.waypoint(tcp, yaw, 1.0, speed=APPROACH_SPEED),
            right.waypoint(tcp, yaw, 0.0, hold=3),
            left.waypoint(left.tcp_position, left.yaw, 1.0, hold=2),
            left.waypoint((*left.tcp_position[:2], TRANSFER_HEIGHT), left.yaw, 1.0),
        ]

    def _right_places(self, kinematics: RobotKinematics, command: ExpertCommand) -> list[Waypoint]:
        """The right hand lays the pen along the zone, its centre on the zone's, as it holds it;
        the left hand goes back over its own half."""
        left, right = TopDownArm.every(self.robot, kinematics, command)
        grip = right.grip(self.scene, self.pen)
        pen_yaw = finger_yaw(self.scene.pose(self.pen)[1])
        # Either way along the zone lays the pen in it: the turn closer to the pen's yaw now.
        place_xy, place_yaw = grip.tcp_for(self.zone_xy, nearest_symmetric_yaw(self.zone_yaw, pen_yaw, math.pi))
        place_height = RELEASE_CLEARANCE + PEN.height / 2 - grip.height
        return [
            Waypoint(
                (
                    left.goal((*LEFT_REST_XY, TRANSFER_HEIGHT), left.yaw, 1.0),
                    right.goal((*place_xy, TRANSFER_HEIGHT), place_yaw, 0.0),
                )
            ),
            right.waypoint((*place_xy, place_height), place_yaw, 0.0, speed=APPROACH_SPEED),
            right.waypoint((*place_xy, place_height), place_yaw, 1.0, hold=2),
            right.waypoint((*place_xy, TRANSFER_HEIGHT), place_yaw, 1.0),
        ]


@register_task
class TransportPen(Task):
    name = "transport_pen"
    summary = "bimanual: the left arm hands a pen to the right arm, which lays it in a zone"
    variants = ("easy",)
    # Left (first) arm: where the pen lies, and the handover; right arm: the handover and the zone.
    needs = TaskNeeds(
        arms=2,
        opening=PEN.size[0] + 0.006,
        places=(
            (*rectangle_corners(PEN_X, PEN_Y), (HANDOVER_XY[0], HANDOVER_XY[1] + HOLD_OFFSET)),
            ((HANDOVER_XY[0], HANDOVER_XY[1] - HOLD_OFFSET), *rectangle_corners(ZONE_X, ZONE_Y)),
        ),
    )

    def build(self, scene: Scene, robot: SimRobot, variant: str, rng: np.random.Generator) -> TransportPenEpisode:
        pen_xy = np.array([rng.uniform(*PEN_X), rng.uniform(*PEN_Y)])
        pen = scene.spawn(PEN, pen_xy, yaw=rng.uniform(-PEN_YAW, PEN_YAW))
        zone_xy, zone_yaw = np.array([rng.uniform(*ZONE_X), rng.uniform(*ZONE_Y)]), rng.uniform(-ZONE_YAW, ZONE_YAW)
        spawn_marker(scene, "green", zone_xy, zone_yaw, ZONE_SIZE)
        return TransportPenEpisode(scene, robot, pen, zone_xy, zone_yaw)
