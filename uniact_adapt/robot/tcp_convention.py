"""The toolkit's TCP convention on a URDF that follows another one.

The scripted experts and the end-effector interfaces take the TCP's z axis as the approach
direction and its x axis as the finger opening axis (the AIRBOT template's `tcp`). A URDF's own
tool frame may point any way. `convention_rotation` measures, at the zero posture, the approach
direction (from the last arm joint to the tool frame) and the opening direction (how the first
gripper jaw's tip, taken at the tool frame, moves from closed to open), and gives the rotation
from the tool frame to a frame with those axes; `set_fixed_frame` writes that frame into a URDF
as a massless link on a fixed joint, so both simulators see it and nothing else changes.
`fingertip_depth` measures how far the gripper reaches beyond the TCP, so that the TCP can be
moved to sit `FINGERTIP_CLEARANCE` short of the fingertips, where the experts expect it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from uniact_adapt.config import write_text_atomic
from uniact_adapt.robot.kinematics import frame_id
from uniact_adapt.robot.spec import RobotSpec
from uniact_adapt.robot.urdf import parse_urdf_xml, quiet_c_output

with quiet_c_output():
    import pybullet as p  # prints its build time on first import

# Below this angle (rad) a tool frame already follows the convention and is kept as it is.
KEEP_ANGLE = math.radians(5)
# The TCP sits this far short of the fingertips along the approach, as on the templates (the
# experts' grasp heights assume it), within this tolerance.
FINGERTIP_CLEARANCE = 0.01
CLEARANCE_TOLERANCE = 0.003
# A single jaw closing against a fixed one holds an object against the fixed jaw, whose tip a
# URDF's tool frame usually marks: the TCP goes this far toward the moving jaw (along x), where
# the centre of the tasks' 3 cm cubes then sits (half the cube and a few mm of the jaw's pad).
ONE_JAW_OFFSET = 0.018
# A tool frame this close (m) to the last arm joint says nothing about the approach direction:
# its own z is taken as the approach.
MIN_TOOL_LENGTH = 0.01
# A last arm joint whose axis lies within this (rad) of the wrist-to-tool direction is a wrist roll.
ROLL_AXIS_ANGLE = math.radians(15)


def _joint_axis(model: pin.Model, name: str) -> np.ndarray:
    """A revolute joint's axis in its own frame (Pinocchio names the axis in the joint's type)."""
    shortname = model.joints[model.getJointId(name)].shortname()
    for axis, vector in (("RX", [1.0, 0.0, 0.0]), ("RY", [0.0, 1.0, 0.0]), ("RZ", [0.0, 0.0, 1.0])):
        if shortname.startswith(f"JointModel{axis}"):
            return np.array(vector)
    joint = model.joints[model.getJointId(name)]
    return np.asarray(getattr(joint, "axis", [0.0, 0.0, 1.0]), dtype=float)


def _placements(model: pin.Model, positions: dict[str, float]) -> pin.Data:
    data = model.createData()
    q = pin.neutral(model)
    for name, value in positions.items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    return data


def convention_rotation(urdf_path: Path, tcp_frame: str, arm_joints: list[str], gripper_joints: list[str],
                        gripper_open: list[float], gripper_closed: list[float]) -> np.ndarray:
    """Rotation (3, 3) from the URDF's tool frame to a frame with z = approach, x = opening."""
    model = pin.buildModelFromUrdf(str(urdf_path))
    tool = frame_id(model, tcp_frame)
    closed = _placements(model, dict(zip(gripper_joints, gripper_closed)))
    tcp = closed.oMf[tool]
    wrist = closed.oMi[model.getJointId(arm_joints[-1])].translation
    along = tcp.translation - wrist
    approach = tcp.rotation.T @ along / np.linalg.norm(along) if np.linalg.norm(along) > MIN_TOOL_LENGTH else np.array([0.0, 0.0, 1.0])
    # A last joint that rolls about (nearly) the approach is the approach: turning it then turns
    # the fingers' yaw without tilting them (the tool frame may sit off its axis, by a fixed jaw).
    roll_axis = tcp.rotation.T @ closed.oMi[model.getJointId(arm_joints[-1])].rotation @ _joint_axis(model, arm_joints[-1])
    if abs(float(roll_axis @ approach)) > math.cos(ROLL_AXIS_ANGLE):
        approach = roll_axis * math.copysign(1.0, float(roll_axis @ approach))
    opening = None
    if gripper_joints:
        jaw = model.getJointId(gripper_joints[0])
        tip = closed.oMi[jaw].actInv(tcp.translation)
        opened = _placements(model, dict(zip(gripper_joints, gripper_open)))
        moved = opened.oMi[jaw].act(tip) - closed.oMi[jaw].act(tip)
        opening = tcp.rotation.T @ moved
    if opening is None or np.linalg.norm(np.cross(opening, approach)) < 1e-6:
        # No gripper (or one moving along the approach): any axis across the approach.
        opening = np.cross(approach, [1.0, 0.0, 0.0] if abs(approach[0]) < 0.9 else [0.0, 1.0, 0.0])
    x = opening - (opening @ approach) * approach
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(approach, x), approach], axis=1)


def needs_new_frame(rotation: np.ndarray) -> bool:
    return float(np.linalg.norm(pin.log3(rotation))) > KEEP_ANGLE


def set_fixed_frame(urdf_path: Path, parent_link: str, name: str, rotation: np.ndarray, translation=(0.0, 0.0, 0.0)) -> None:
    """Put link `name` on a fixed joint to `parent_link`, turned by `rotation` and moved by
    `translation` (in the parent's axes), into the URDF file, replacing an earlier one of that
    name (rewritten in place; a tiny inertial, since PyBullet gives a link without one 1 kg)."""
    robot = parse_urdf_xml(Path(urdf_path))  # keeps the file's comments
    for element in list(robot):
        if (element.tag == "link" and element.get("name") == name) or (element.tag == "joint" and element.get("name") == f"{name}_joint"):
            robot.remove(element)
    link = ET.SubElement(robot, "link", name=name)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "mass", value="1e-6")
    ET.SubElement(inertial, "inertia", ixx="1e-9", ixy="0", ixz="0", iyy="1e-9", iyz="0", izz="1e-9")
    joint = ET.SubElement(robot, "joint", name=f"{name}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=parent_link)
    ET.SubElement(joint, "child", link=name)
    rpy = pin.rpy.matrixToRpy(rotation)
    ET.SubElement(joint, "origin", xyz=" ".join(f"{v:.6f}" for v in translation), rpy=" ".join(f"{v:.9f}" for v in rpy))
    ET.indent(robot)
    write_text_atomic(Path(urdf_path), ET.tostring(robot, encoding="unicode") + "\n")


def fingertip_depth(urdf_path: Path, spec: RobotSpec, arm_index: int = 0) -> float | None:
    """How far beyond the TCP, along its approach axis, the gripper reaches (m): at home with the
    gripper open, the farthest corner of PyBullet's bounding boxes of every link after the last
    arm joint. None when the robot has no such link."""
    arm = spec.arms[arm_index]
    client = p.connect(p.DIRECT)
    try:
        with quiet_c_output():
            body = p.loadURDF(str(urdf_path), basePosition=spec.base_pose.xyz, baseOrientation=p.getQuaternionFromEuler(spec.base_pose.rpy),
                              useFixedBase=True, physicsClientId=client)
        infos = [p.getJointInfo(body, index, physicsClientId=client) for index in range(p.getNumJoints(body, physicsClientId=client))]
        joint_index = {info[1].decode(): info[0] for info in infos}
        link_index = {info[12].decode(): info[0] for info in infos}
        for name, value in zip(arm.joints, arm.home):
            p.resetJointState(body, joint_index[name], value, physicsClientId=client)
        if arm.gripper is not None:
            for name, value in zip(arm.gripper.joints, arm.gripper.open):
                p.resetJointState(body, joint_index[name], value, physicsClientId=client)
        wrist = joint_index[arm.joints[-1]]
        parents = {info[0]: info[16] for info in infos}

        def after_wrist(index: int) -> bool:
            while index >= 0:
                if index == wrist:
                    return True
                index = parents[index]
            return False

        tcp = link_index.get(arm.tcp_frame, joint_index.get(arm.tcp_frame))
        state = p.getLinkState(body, tcp, computeForwardKinematics=True, physicsClientId=client)
        position, rotation = np.array(state[4]), np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        depths = []
        for index in (i for i in parents if after_wrist(i)):
            low, high = (np.array(corner) for corner in p.getAABB(body, index, physicsClientId=client))
            if np.all(high - low < 1e-6):
                continue  # a frame-only link
            corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1]) for z in (low[2], high[2])])
            depths.append(float(np.max((corners - position) @ rotation[:, 2])))
        return max(depths) if depths else None
    finally:
        p.disconnect(client)
