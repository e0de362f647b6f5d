"""The toolkit's TCP convention on a URDF that follows another one.

The scripted experts and the end-effector interfaces take the TCP's z axis as the approach
direction and its x axis as the finger opening axis (the AIRBOT template's `tcp`). A URDF's own
tool frame may point any way. `convention_rotation` measures, at the zero posture, the approach
direction (from the last arm joint to the tool frame) and the opening direction (how the first
gripper jaw's tip, taken at the tool frame, moves from closed to open), and gives the rotation
from the tool frame to a frame with those axes; `set_fixed_frame` writes that frame into a URDF
as a massless link on a fixed joint, so both simulators see it and nothing else changes.
`fingertip_depth` measures how far the gripper reaches beyond the TCP, so that the TCP can be
moved to sit `FINGERTIP_CLEARANCE` short of the fingertips, where the experts expect it, and
`fixed_jaw_face` where a fixed jaw's inner face is, for a gripper with one moving jaw.
"""

from __future__ import annotations

import contextlib
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from uniact_adapt.config import write_text_atomic
from uniact_adapt.robot.kinematics import frame_id
from uniact_adapt.robot.mesh_files import read_triangles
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
# A single jaw closing against a fixed one holds an object against the fixed jaw: the TCP goes
# this far from the fixed jaw's inner face (`fixed_jaw_face`, its innermost collision point
# within `JAW_FACE_BAND` of its tip) toward the moving jaw, so that a 3 cm cube's side is beside
# the fixed jaw and the moving jaw does not shove the cube across; and it sits this far short of
# the fingertips, so that the tapered tips of such jaws hold the cube with their broad part (3 mm
# above the table at the grasp height). Chosen on the SO-101 by benchmarks/one_jaw_offset.py
# (results in docs/your-own-robot.md).
FIXED_JAW_TO_TCP = 0.013
ONE_JAW_CLEARANCE = 0.019
JAW_FACE_BAND = 0.02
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


def convention_rotation(
    urdf_path: Path,
    tcp_frame: str,
    arm_joints: list[str],
    gripper_joints: list[str],
    gripper_open: list[float],
    gripper_closed: list[float],
) -> np.ndarray:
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


@dataclass
class _PosedGripper:
    """The robot in a PyBullet client at home with the gripper open, and its TCP frame there."""

    client: int
    body: int
    parents: dict[int, int]  # link index → parent link index (-1: the base)
    fixed: dict[int, bool]  # link index → whether its joint is fixed
    wrist: int  # the last arm joint's link index
    moving_jaws: list[int]  # the gripper joints' link indices
    tcp_position: np.ndarray
    tcp_rotation: np.ndarray

    def after(self, index: int, ancestor: int) -> bool:
        while index >= 0:
            if index == ancestor:
                return True
            index = self.parents[index]
        return False

    def gripper_links(self) -> list[int]:
        return [i for i in self.parents if self.after(i, self.wrist)]

    def corners(self, index: int) -> np.ndarray | None:
        """The corners of a link's bounding box (world), None for a frame-only link."""
        low, high = (np.array(corner) for corner in p.getAABB(self.body, index, physicsClientId=self.client))
        if np.all(high - low < 1e-6):
            return None
        return np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1]) for z in (low[2], high[2])])

    def collision_points(self, index: int) -> np.ndarray | None:
        """World points of a link's collision shapes: mesh vertices where the mesh can be read,
        else the bounding box's corners."""
        shapes = p.getCollisionShapeData(self.body, index, physicsClientId=self.client)
        if not shapes:
            return None  # a frame-only link (PyBullet still gives it a millimetre box)
        state = p.getLinkState(self.body, index, computeForwardKinematics=True, physicsClientId=self.client)
        points = []
        for shape in shapes:
            geometry, scale, mesh = shape[2], np.array(shape[3]), shape[4].decode()
            triangles = read_triangles(Path(mesh)) if geometry == p.GEOM_MESH and mesh else None
            if triangles is None:
                return self.corners(index)
            # Shape frames are given in the link's inertial frame, as the link's world pose is.
            position, orientation = p.multiplyTransforms(state[0], state[1], shape[5], shape[6])
            rotation = np.array(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
            points.append((triangles.reshape(-1, 3) * scale) @ rotation.T + np.array(position))
        return np.concatenate(points)


@contextlib.contextmanager
def _posed_gripper(urdf_path: Path, spec: RobotSpec, arm_index: int) -> Iterator[_PosedGripper]:
    arm = spec.arms[arm_index]
    client = p.connect(p.DIRECT)
    try:
        with quiet_c_output():
            body = p.loadURDF(
                str(urdf_path),
                basePosition=spec.base_pose.xyz,
                baseOrientation=p.getQuaternionFromEuler(spec.base_pose.rpy),
                useFixedBase=True,
                physicsClientId=client,
            )
        infos = [p.getJointInfo(body, index, physicsClientId=client) for index in range(p.getNumJoints(body, physicsClientId=client))]
        joint_index = {info[1].decode(): info[0] for info in infos}
        link_index = {info[12].decode(): info[0] for info in infos}
        for name, value in zip(arm.joints, arm.home):
            p.resetJointState(body, joint_index[name], value, physicsClientId=client)
        jaws = arm.gripper.joints if arm.gripper is not None else []
        for name, value in zip(jaws, arm.gripper.open if arm.gripper is not None else []):
            p.resetJointState(body, joint_index[name], value, physicsClientId=client)
        tcp = link_index.get(arm.tcp_frame, joint_index.get(arm.tcp_frame))
        state = p.getLinkState(body, tcp, computeForwardKinematics=True, physicsClientId=client)
        yield _PosedGripper(
            client,
            body,
            {info[0]: info[16] for info in infos},
            {info[0]: info[2] == p.JOINT_FIXED for info in infos},
            joint_index[arm.joints[-1]],
            [joint_index[name] for name in jaws],
            np.array(state[4]),
            np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3),
        )
    finally:
        p.disconnect(client)


def fingertip_depth(urdf_path: Path, spec: RobotSpec, arm_index: int = 0) -> float | None:
    """How far beyond the TCP, along its approach axis, the gripper reaches (m): at home with the
    gripper open, the farthest corner of PyBullet's bounding boxes of every link after the last
    arm joint. None when the robot has no such link."""
    with _posed_gripper(urdf_path, spec, arm_index) as posed:
        depths = []
        for index in posed.gripper_links():
            corners = posed.corners(index)
            if corners is not None:
                depths.append(float(np.max((corners - posed.tcp_position) @ posed.tcp_rotation[:, 2])))
        return max(depths) if depths else None


def fixed_jaw_face(urdf_path: Path, spec: RobotSpec, arm_index: int = 0) -> float | None:
    """For one moving jaw against a fixed one: where the fixed jaw's inner face lies along the
    TCP's x axis (toward the moving jaw), from the TCP (m), at home with the gripper open: the
    farthest collision point of the links rigidly attached to the jaw's parent (the moving jaw
    excluded) within `JAW_FACE_BAND` of the fingertips. None when there are no such points."""
    with _posed_gripper(urdf_path, spec, arm_index) as posed:
        if len(posed.moving_jaws) != 1:
            return None
        jaw = posed.moving_jaws[0]
        holder = posed.parents[jaw]
        if holder < 0:
            return None  # a jaw on the robot's root link: no arm before it
        rigid = [holder] + [i for i in posed.parents if i != jaw and not posed.after(i, jaw) and _rigidly_on(posed, i, holder)]
        points = [c for c in (posed.collision_points(i) for i in rigid) if c is not None]
        if not points:
            return None
        local = (np.concatenate(points) - posed.tcp_position) @ posed.tcp_rotation
        tips = local[:, 2].max()
        near_tips = local[local[:, 2] > tips - JAW_FACE_BAND]
        return float(near_tips[:, 0].max())


def _rigidly_on(posed: _PosedGripper, index: int, holder: int) -> bool:
    """Whether link `index` hangs from `holder` through fixed joints only."""
    while index >= 0 and index != holder:
        if not posed.fixed[index]:
            return False
        index = posed.parents[index]
    return index == holder
