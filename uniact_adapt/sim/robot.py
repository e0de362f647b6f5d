"""A robot spec's URDF in a PyBullet scene, driven by joint position control.

Joints are found by name (PyBullet's link index equals its joint index, fixed joints included).
Every motor command passes explicit forces, the URDF's effort limits: without them PyBullet's
position control ignores the limits. Fingers are commanded one by one (PyBullet ignores
`<mimic>`), their positions always from `GripperSpec.joint_positions`. Every other moving joint
(the rest of a whole-robot URDF: a torso, the other arm, a head) is held where robot.yaml's
`rest_posture` puts it (0 by default), as the kinematic model has it, so that the simulated TCP
is where the IK put it.
PyBullet's default motors only damp such joints, leaving them wherever gravity or a contact
pushes them: on example-robot-data's Alex, the right hand resting on the table turned the spine
by half a radian and the left TCP missed the cube by 8 cm.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from uniact_adapt.errors import ConfigError
from uniact_adapt.robot.spec import RobotSpec
from uniact_adapt.robot.urdf import quiet_c_output
from uniact_adapt.sim.scene import Scene, p

# Fraction of the position error the motor constraint removes per physics step. Measured on the
# AIRBOT stack_cube expert at 240 Hz: PyBullet's default 0.1 lags 6 mrad (median), 0.3 lags
# 0.2 mrad (max 1.4), 0.6 overshoots (max 13 mrad).
ARM_POSITION_GAIN = 0.3
FINGER_POSITION_GAIN = 0.3


class SimRobot:
    """The robot loaded into a scene at the spec's base pose, with a fixed base."""

    def __init__(self, scene: Scene, spec: RobotSpec, urdf_path: Path):
        self.scene = scene
        self.spec = spec
        client = scene.client
        self._client = client
        base = spec.base_pose
        with quiet_c_output():  # PyBullet warns on stdout about URDF details it ignores
            self.body = p.loadURDF(
                str(urdf_path),
                basePosition=base.xyz,
                baseOrientation=p.getQuaternionFromEuler(base.rpy),
                useFixedBase=True,
                flags=p.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=client,
            )
        joints, links, effort = {}, {}, {}
        for index in range(p.getNumJoints(self.body, physicsClientId=client)):
            info = p.getJointInfo(self.body, index, physicsClientId=client)
            joints[info[1].decode()] = index
            links[info[12].decode()] = index
            effort[index] = info[10]
        self._root_link = p.getBodyInfo(self.body, physicsClientId=client)[0].decode()
        # A frame name is a link or a joint (whose frame is its child link's), as in Pinocchio.
        self._frames = {**joints, **links, self._root_link: -1}

        def index_of(name: str) -> int:
            if name not in joints:
                raise ConfigError(str(urdf_path), "", f"PyBullet finds no joint {name!r}")
            return joints[name]

        self.arm_joints = [index_of(j) for arm in spec.arms for j in arm.joints]
        self.finger_joints = [[index_of(j) for j in arm.gripper.joints] if arm.gripper else [] for arm in spec.arms]
        self._all_fingers = [j for fingers in self.finger_joints for j in fingers]
        self._forces = [effort[j] for j in self.arm_joints + self._all_fingers]
        weak = [name for name, index in joints.items() if index in self.arm_joints + self._all_fingers and effort[index] <= 0]
        if weak:
            raise ConfigError(str(urdf_path), "", f"joint {weak[0]!r} has no effort limit; position control needs one (<limit effort=...>)")
        self._hold_other_joints(joints, effort)
        self._gains = [ARM_POSITION_GAIN] * len(self.arm_joints) + [FINGER_POSITION_GAIN] * len(self._all_fingers)
        self._tcp_frames = [arm.tcp_frame for arm in spec.arms]
        self._base_frames = [arm.base_frame for arm in spec.arms]
        # The root link's frame is offset from the pose PyBullet reports for it (its inertial frame).
        inertial_position, inertial_orientation = p.getDynamicsInfo(self.body, -1, physicsClientId=client)[3:5]
        self._root_from_inertial = p.invertTransform(inertial_position, inertial_orientation)
        for name in self._tcp_frames + self._base_frames + [c.frame for c in spec.cameras if c.frame != "world"]:
            if name not in self._frames:
                raise ConfigError(str(urdf_path), "", f"PyBullet finds no link or joint {name!r}")

    def _hold_other_joints(self, joints: dict[str, int], effort: dict[int, float]) -> None:
        commanded = set(self.arm_joints + self._all_fingers)
        rest = {
            index: self.spec.rest_posture.get(name, 0.0)
            for name, index in joints.items()
            if index not in commanded and p.getJointInfo(self.body, index, physicsClientId=self._client)[2] != p.JOINT_FIXED
        }
        if not rest:
            return
        for index, value in rest.items():
            p.resetJointState(self.body, index, value, targetVelocity=0.0, physicsClientId=self._client)
        # A joint the URDF gives no effort is held as hard as the strongest joint.
        strongest = max(effort.values())
        p.setJointMotorControlArray(
            self.body,
            list(rest),
            p.POSITION_CONTROL,
            targetPositions=list(rest.values()),
            forces=[effort[index] if effort[index] > 0 else strongest for index in rest],
            positionGains=[ARM_POSITION_GAIN] * len(rest),
            physicsClientId=self._client,
        )

    def moved_links_touching(self) -> list[str]:
        """Links that some joint moves (not the base nor what is bolted to it) and that touch
        another body (the table, an object): at home, a sign that part of the robot rests on the
        table and pushes on the rest."""
        client = self._client
        moved = {}
        for index in range(p.getNumJoints(self.body, physicsClientId=client)):
            info = p.getJointInfo(self.body, index, physicsClientId=client)
            parent = info[16]
            if info[2] != p.JOINT_FIXED or (parent >= 0 and parent in moved):
                moved[index] = info[12].decode()
        touching = {contact[3] for contact in p.getContactPoints(bodyA=self.body, physicsClientId=client) if contact[2] != self.body}
        return sorted(moved[index] for index in touching if index in moved)

    def _finger_targets(self, gripper: np.ndarray) -> list[float]:
        targets = []
        for arm, opening in zip(self.spec.arms, np.asarray(gripper, dtype=float)):
            if arm.gripper:
                targets += arm.gripper.joint_positions(float(opening))
        return targets

    def reset(self, q: np.ndarray, gripper: np.ndarray) -> None:
        """Teleport to a posture (arm joints concatenated, one opening per arm) and hold it."""
        targets = list(np.asarray(q, dtype=float)) + self._finger_targets(gripper)
        for joint, value in zip(self.arm_joints + self._all_fingers, targets):
            p.resetJointState(self.body, joint, value, targetVelocity=0.0, physicsClientId=self._client)
        self.command(q, gripper)

    def command(self, q: np.ndarray, gripper: np.ndarray) -> None:
        """Position targets for the next physics steps, at most the URDF effort per joint."""
        p.setJointMotorControlArray(
            self.body,
            self.arm_joints + self._all_fingers,
            p.POSITION_CONTROL,
            targetPositions=list(np.asarray(q, dtype=float)) + self._finger_targets(gripper),
            forces=self._forces,
            positionGains=self._gains,
            physicsClientId=self._client,
        )

    def joint_positions(self) -> np.ndarray:
        """Measured arm joints, arms concatenated."""
        states = p.getJointStates(self.body, self.arm_joints, physicsClientId=self._client)
        return np.array([s[0] for s in states])

    def gripper_openings(self) -> np.ndarray:
        """Measured opening in [0, 1] per arm (1 for an arm without a gripper)."""
        openings = []
        for arm, fingers in zip(self.spec.arms, self.finger_joints):
            if not arm.gripper:
                openings.append(1.0)
                continue
            states = p.getJointStates(self.body, fingers, physicsClientId=self._client)
            openings.append(arm.gripper.opening([s[0] for s in states]))
        return np.array(openings)

    def frame_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of a URDF link or joint frame."""
        index = self._frames[name]
        if index == -1:
            com_position, com_orientation = p.getBasePositionAndOrientation(self.body, physicsClientId=self._client)
            position, orientation = p.multiplyTransforms(com_position, com_orientation, *self._root_from_inertial)
        else:
            state = p.getLinkState(self.body, index, computeForwardKinematics=True, physicsClientId=self._client)
            position, orientation = state[4], state[5]  # the URDF link frame, not the centre of mass [0:2]
        return np.array(position), np.array(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)

    def tcp_poses(self) -> np.ndarray:
        """Per arm, the measured TCP position and quaternion (x, y, z, qx, qy, qz, qw) in the
        arm's base frame (the frame of the end-effector interfaces), arms concatenated."""
        poses = []
        for tcp, base in zip(self._tcp_frames, self._base_frames):
            base_position, base_rotation = self.frame_pose(base)
            tcp_position, tcp_rotation = self.frame_pose(tcp)
            position = base_rotation.T @ (tcp_position - base_position)
            poses.append(np.concatenate([position, rotation_to_quaternion(base_rotation.T @ tcp_rotation)]))
        return np.concatenate(poses)

    def touches(self, body: int) -> bool:
        """Whether any link of the robot is in contact with a body."""
        return self.scene.in_contact(self.body, body)


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """x, y, z, w (PyBullet's order), with w >= 0 so that one rotation has one encoding."""
    quaternion = pin.Quaternion(np.asarray(rotation, dtype=float)).coeffs()
    return quaternion if quaternion[3] >= 0 else -quaternion
