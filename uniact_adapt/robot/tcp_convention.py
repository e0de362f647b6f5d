"""The toolkit's TCP convention on a URDF that follows another one.

The scripted experts and the end-effector interfaces take the TCP's z axis as the approach
direction and its x axis as the finger opening axis (the AIRBOT template's `tcp`). A URDF's own
tool frame may point any way. `convention_rotation` measures, at the zero posture, the approach
direction (from the last arm joint to the tool frame) and the opening direction (how the first
gripper jaw's tip, taken at the tool frame, moves from closed to open), and gives the rotation
from the tool frame to a frame with those axes; `add_fixed_frame` writes that frame into a URDF
as a massless link on a fixed joint, so both simulators see it and nothing else changes.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from uniact_adapt.config import write_text_atomic
from uniact_adapt.robot.kinematics import frame_id
from uniact_adapt.robot.urdf import parse_urdf_xml

# Below this angle (rad) a tool frame already follows the convention and is kept as it is.
KEEP_ANGLE = math.radians(5)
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


def add_fixed_frame(urdf_path: Path, parent_link: str, name: str, rotation: np.ndarray) -> None:
    """Add link `name` on a fixed joint to `parent_link`, turned by `rotation`, to the URDF file
    (rewritten in place; a tiny inertial, since PyBullet gives a link without one 1 kg)."""
    robot = parse_urdf_xml(Path(urdf_path))  # keeps the file's comments
    link = ET.SubElement(robot, "link", name=name)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "mass", value="1e-6")
    ET.SubElement(inertial, "inertia", ixx="1e-9", ixy="0", ixz="0", iyy="1e-9", iyz="0", izz="1e-9")
    joint = ET.SubElement(robot, "joint", name=f"{name}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=parent_link)
    ET.SubElement(joint, "child", link=name)
    rpy = pin.rpy.matrixToRpy(rotation)
    ET.SubElement(joint, "origin", xyz="0 0 0", rpy=" ".join(f"{v:.9f}" for v in rpy))
    ET.indent(robot)
    write_text_atomic(Path(urdf_path), ET.tostring(robot, encoding="unicode") + "\n")
