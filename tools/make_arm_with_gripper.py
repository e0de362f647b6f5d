#!/usr/bin/env python3
"""Generate primitive-geometry URDFs of public arms, each with this project's parallel gripper.

Writes ``robot_templates/<name>/<name>.urdf`` for every arm in ``ARMS`` (KUKA LBR iiwa 7,
UFACTORY xArm6, Universal Robots UR5, Unitree Z1). The pretraining tasks need every arm to grasp
top-down with one gripper convention; the public models have no gripper (iiwa, UR5), a
four-bar-linkage gripper of six mimic joints whose closed loop neither PyBullet nor Pinocchio
model (xArm), or a one-jaw gripper whose frame points the approach along x (Z1).

What is kept from the source URDF (``pybullet_data`` or ``example-robot-data``): the kinematic
chain from the root link to the flange link (joint names, origins, axes, limits, efforts,
velocities) and every chain link's ``<inertial>``, verbatim. What is replaced: visual and
collision meshes, by primitives (a housing cylinder on each joint axis and a cylinder from each
link's origin to its child joint), because TinyRenderer's cost grows with triangles; links
outside the chain are dropped.

The gripper is the AIRBOT G2-like one of ``tools/make_airbot_urdf.py`` (same body, fingers,
stroke and masses), mounted on the flange by a fixed joint ``gripper_mount``:

* ``gripper_base`` z = the flange's outward axis; ``finger_left_joint`` / ``finger_right_joint``
  move ``finger_left`` / ``finger_right`` along +x / -x, each prismatic in [0, 0.036] m, 0 =
  closed (pads touching), 0.036 = open (72 mm gap). No ``<mimic>``: command both.
* TCP frame ``tcp``: the fingertip centre, 1 cm above the fingertips; z = approach direction,
  x = finger opening axis, y = z cross x (the AIRBOT template's convention).

Floats are written with ``%.9g``, so reruns reproduce the files byte for byte. Needs numpy and,
to locate the source URDFs, pybullet_data and example-robot-data-loaders. Run
``python tools/make_arm_with_gripper.py`` from anywhere.
"""

from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from make_airbot_urdf import (
    FINGER_EFFORT,
    FINGER_STROKE,
    FINGER_TIP_Z,
    FINGER_VELOCITY,
    FLANGE_Z,
    GRIPPER_BODY_END_Z,
    MASSES,
    TCP_Z,
    Prim,
    _frame_link_xml,
    _inertial_xml,
    _joint_xml,
    _link_xml,
    cylinder_between,
    fv,
    rpy_to_matrix,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
GRIPPER_BODY_LENGTH = GRIPPER_BODY_END_Z - FLANGE_Z
FINGER_LENGTH = FINGER_TIP_Z - GRIPPER_BODY_END_Z
TCP_FROM_FLANGE = TCP_Z - FLANGE_Z
MATERIALS = {
    "arm_body": (0.9, 0.9, 0.88, 1.0),
    "arm_joint": (0.3, 0.32, 0.36, 1.0),
    "gripper_body": (0.15, 0.15, 0.17, 1.0),
    "gripper_finger": (0.55, 0.57, 0.6, 1.0),
}


@dataclass(frozen=True)
class ArmSource:
    """Where an arm's chain comes from and where its flange is."""

    title: str
    source: str  # `<package>://<path>`, as a robot.yaml `urdf` field
    root_link: str
    flange_link: str
    # The gripper mount in the flange link's frame: its z axis points out of the flange.
    mount_xyz: tuple[float, float, float]
    mount_rpy: tuple[float, float, float]
    # Primitive radii (m): joint housings and link segments, sized to look like the arm.
    housing_radius: float
    segment_radius: float


ARMS = {
    "kuka_iiwa": ArmSource(
        "KUKA LBR iiwa 7 R800",
        "pybullet_data://kuka_iiwa/model.urdf",
        "lbr_iiwa_link_0",
        "lbr_iiwa_link_7",
        # The media flange is 0.126 m from the J6 axis; joint 7 sits 0.081 m from it.
        (0.0, 0.0, 0.045),
        (0.0, 0.0, 0.0),
        0.065,
        0.055,
    ),
    "xarm6": ArmSource(
        "UFACTORY xArm6",
        "pybullet_data://xarm/xarm6_robot.urdf",
        "link_base",
        "link6",
        # link6's origin is the flange (the vendor gripper mounts there with an identity joint).
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        0.05,
        0.04,
    ),
    "ur5": ArmSource(
        "Universal Robots UR5",
        "example-robot-data://ur_description/urdf/ur5_robot.urdf",
        "base_link",
        "wrist_3_link",
        # The URDF's own `tool0` flange frame.
        (0.0, 0.0823, 0.0),
        (-math.pi / 2, 0.0, 0.0),
        0.055,
        0.045,
    ),
    "z1": ArmSource(
        "Unitree Z1",
        "example-robot-data://z1_description/urdf/z1.urdf",
        "link00",
        "link06",
        # Where the vendor gripper's stator is fixed; the flange faces link06's +x.
        (0.051, 0.0, 0.0),
        (0.0, math.pi / 2, 0.0),
        0.04,
        0.03,
    ),
}


def source_path(reference: str) -> Path:
    scheme, _, subpath = reference.partition("://")
    if scheme == "pybullet_data":
        import pybullet_data

        return Path(pybullet_data.getDataPath()) / subpath
    import example_robot_data

    return Path(example_robot_data.getModelPath(subpath)) / subpath


def _vector(text: str | None) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.zeros(3)


@dataclass(frozen=True)
class ChainJoint:
    name: str
    kind: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray | None
    limit: tuple[float, float, float, float] | None


def read_chain(root: ET.Element, arm: ArmSource) -> list[ChainJoint]:
    """The joints from the root link to the flange link, in order."""
    by_child = {}
    for joint in root.findall("joint"):
        origin, axis, limit = joint.find("origin"), joint.find("axis"), joint.find("limit")
        by_child[joint.find("child").get("link")] = ChainJoint(
            name=joint.get("name"),
            kind=joint.get("type"),
            parent=joint.find("parent").get("link"),
            child=joint.find("child").get("link"),
            xyz=_vector(origin.get("xyz") if origin is not None else None),
            rpy=_vector(origin.get("rpy") if origin is not None else None),
            axis=_vector(axis.get("xyz")) if axis is not None and joint.get("type") != "fixed" else None,
            limit=tuple(float(limit.get(k)) for k in ("lower", "upper", "effort", "velocity"))
            if limit is not None and joint.get("type") != "fixed"
            else None,
        )
    chain, link = [], arm.flange_link
    while link != arm.root_link:
        if link not in by_child:
            raise ValueError(f"{arm.source}: no joint chain from {arm.root_link} to {arm.flange_link}")
        chain.append(by_child[link])
        link = by_child[link].parent
    return chain[::-1]


def _axis_housing(axis: np.ndarray, radius: float) -> Prim:
    direction = axis / np.linalg.norm(axis)
    return cylinder_between(-radius * direction, radius * direction, radius, "arm_joint")


def arm_link_xml(name: str, inertial: ET.Element | None, prims: list[Prim]) -> list[str]:
    """A chain link: the source's inertial verbatim (a tiny one when it has none), primitive shapes."""
    if inertial is None:
        lines = [f'  <link name="{name}">', *_inertial_xml(1e-3, np.zeros(3), np.eye(3) * 1e-9, "    ")]
    else:
        lines = [f'  <link name="{name}">', "    " + ET.tostring(inertial, encoding="unicode").strip()]
    for tag in ("visual", "collision"):
        for prim in prims:
            lines += [
                f"    <{tag}>",
                f'      <origin xyz="{fv(prim.xyz)}" rpy="{fv(prim.rpy)}"/>',
                f"      <geometry>{prim.geometry_xml()}</geometry>",
                *([f'      <material name="{prim.material}"/>'] if tag == "visual" else []),
                f"    </{tag}>",
            ]
    return lines + ["  </link>"]


def gripper_xml(flange_link: str, arm: ArmSource) -> list[str]:
    """The G2-like gripper on the flange (the same shapes as the AIRBOT's, in the mount frame)."""
    eye = np.eye(3)
    body = [Prim("box", (0.1, 0.05, GRIPPER_BODY_LENGTH), (0.0, 0.0, GRIPPER_BODY_LENGTH / 2), None, "gripper_body")]
    lines = _link_xml("gripper_base", body, body[0].xyz, MASSES["gripper_base"], "")
    for name, sign in (("finger_left", 1.0), ("finger_right", -1.0)):
        finger = [Prim("box", (0.012, 0.02, FINGER_LENGTH), (sign * 0.006, 0.0, FINGER_LENGTH / 2), None, "gripper_finger")]
        lines += _link_xml(name, finger, finger[0].xyz, MASSES[name], "")
    lines += _frame_link_xml("tcp", comment="tcp: fingertip centre; z = approach, x = finger opening axis, y = z cross x")
    mount = rpy_to_matrix(arm.mount_rpy)
    finger_root = np.array([0.0, 0.0, GRIPPER_BODY_LENGTH])
    limit = (0.0, FINGER_STROKE, FINGER_EFFORT, FINGER_VELOCITY)
    for joint in [
        ("gripper_mount", "fixed", flange_link, "gripper_base", mount, np.array(arm.mount_xyz), None, None),
        ("finger_left_joint", "prismatic", "gripper_base", "finger_left", eye, finger_root, (1, 0, 0), limit),
        ("finger_right_joint", "prismatic", "gripper_base", "finger_right", eye, finger_root, (-1, 0, 0), limit),
        ("tcp_joint", "fixed", "gripper_base", "tcp", eye, np.array([0.0, 0.0, TCP_FROM_FLANGE]), None, None),
    ]:
        lines += _joint_xml(joint, "")
    return lines


def arm_urdf(name: str, arm: ArmSource) -> str:
    root = ET.parse(source_path(arm.source)).getroot()
    chain = read_chain(root, arm)
    inertials = {link.get("name"): link.find("inertial") for link in root.findall("link")}
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by tools/make_arm_with_gripper.py; do not edit by hand. -->",
        f"<!-- {arm.title}: kinematic chain and inertials from {arm.source}; primitive shapes;"
        " this project's G2-like parallel gripper on the flange. -->",
        "<!-- Fingers: prismatic 0 (closed) .. 0.036 m (open) each, no mimic: command both. -->",
        f'<robot name="{name}">',
        *(f'  <material name="{m}"><color rgba="{fv(rgba)}"/></material>' for m, rgba in MATERIALS.items()),
    ]
    # Each link: a housing on the axis of the joint that moves it, a segment to its child joint.
    links = [arm.root_link] + [j.child for j in chain]
    child_origin = {j.parent: j.xyz for j in chain}
    child_origin[arm.flange_link] = np.array(arm.mount_xyz)
    moving_axis = {j.child: j.axis for j in chain if j.axis is not None}
    for link in links:
        prims = []
        if link in moving_axis:
            prims.append(_axis_housing(moving_axis[link], arm.housing_radius))
        else:  # the root: a base plate
            prims.append(Prim("cylinder", (arm.housing_radius * 1.2, 0.02), (0.0, 0.0, 0.01), None, "arm_joint"))
        end = child_origin[link]
        if np.linalg.norm(end) > 1e-6:
            prims.append(cylinder_between(np.zeros(3), end, arm.segment_radius, "arm_body"))
        lines += arm_link_xml(link, inertials.get(link), prims)
    for j in chain:
        lines += _joint_xml((j.name, j.kind, j.parent, j.child, rpy_to_matrix(j.rpy), j.xyz, j.axis, j.limit), "")
    lines += gripper_xml(arm.flange_link, arm)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def generate(root: Path = REPO_ROOT, names: list[str] | None = None) -> list[Path]:
    written = []
    for name in names or list(ARMS):
        path = Path(root) / "robot_templates" / name / f"{name}.urdf"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(arm_urdf(name, ARMS[name]), encoding="utf-8", newline="\n")
        written.append(path)
    return written


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help=f"arms to generate (default: all of {', '.join(ARMS)})")
    parser.add_argument("--out", type=Path, default=REPO_ROOT, help="root to write robot_templates/... under")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(ARMS))
    if unknown:
        parser.error(f"unknown arm {unknown[0]!r}; arms: {', '.join(ARMS)}")
    for path in generate(args.out, args.names):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
