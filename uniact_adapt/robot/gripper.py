"""Grippers as URDFs give them: what kind a gripper is, and how far it opens, in metres.

Kinds (`GripperSpec.kind` in robot.yaml):
- `prismatic_fingers`: one or two sliding fingers (each listed, also when the URDF makes one a
  `<mimic>` of the other: PyBullet ignores mimic joints);
- `revolute_jaws`: one jaw turning against a fixed one (as on low-cost arms such as the SO-100),
  or two turning jaws;
- an arm without a gripper has no `gripper:` at all (push-only tasks).

The opening is measured by forward kinematics: the TCP point is carried rigidly by each jaw
(`jaw_joints`: a four-bar gripper's fingertips, not its linkage) from its closed position to its
open one, and the opening is the sum of how far those points move.
For a sliding finger that is the finger's stroke; for a turning jaw, the chord its tip (taken to
be at the TCP) sweeps. With the jaws touching when closed, that is the widest object they take.
"""

from __future__ import annotations

from pathlib import Path
from typing import get_args

import numpy as np
import pinocchio as pin

from uniact_adapt.errors import ConfigError
from uniact_adapt.robot.kinematics import RobotKinematics, frame_id, rest_configuration
from uniact_adapt.robot.spec import GripperKind, RobotSpec
from uniact_adapt.robot.urdf import UrdfJoint

GRIPPER_KINDS = get_args(GripperKind)
# Jaws whose spread differs by less than this (m) at the two limits give no sign which is closed.
SPREAD_TOLERANCE = 1e-3


def gripper_kind(joint_kinds: list[str]) -> str:
    """The kind of a gripper from its joints' URDF types ("prismatic", "revolute", ...)."""
    if all(kind == "prismatic" for kind in joint_kinds):
        return "prismatic_fingers"
    if all(kind in ("revolute", "continuous") for kind in joint_kinds):
        return "revolute_jaws"
    raise ValueError(f"gripper joints mix types {sorted(set(joint_kinds))}; use only prismatic or only revolute joints")


def jaw_joints(model: pin.Model, names: list[str]) -> list[int]:
    """The gripper joints that carry the jaws' tips: those with the most other gripper joints above
    them. Every finger of a plain gripper; of a four-bar one (each side a driven link, a parallel
    link and a fingertip on them, as the TIAGo Pro's), the fingertips."""
    ids = [model.getJointId(name) for name in names]

    def depth(joint: int) -> int:
        count = 0
        while joint > 0:
            joint = model.parents[joint]
            count += joint in ids
        return count

    deepest = max((depth(i) for i in ids), default=0)
    return [i for i in ids if depth(i) == deepest]


def closed_and_open(urdf_path: Path, joints: list[UrdfJoint]) -> tuple[list[float], list[float]]:
    """Closed and open joint positions from the joints' limits. Closed is where the jaws are
    nearest each other: the mean distance between the centres of mass of the jaws' bodies
    (`jaw_joints`), by forward kinematics at either set of limits. With one moving jaw that
    distance does not exist; closed is then the limit nearer zero, the usual URDF rest pose (a
    four-bar gripper such as the TIAGo Pro's is 0 when open)."""
    nearer_zero = [j.lower if abs(j.lower) <= abs(j.upper) else j.upper for j in joints]
    farther = [j.upper if near == j.lower else j.lower for j, near in zip(joints, nearer_zero)]
    model = pin.buildModelFromUrdf(str(urdf_path))
    jaws = jaw_joints(model, [j.name for j in joints])
    if len(jaws) < 2:
        return nearer_zero, farther
    ids = [model.getJointId(j.name) for j in joints]
    data = model.createData()

    def spread(positions: list[float]) -> float:
        q = pin.neutral(model)
        for joint, value in zip(ids, positions):
            q[model.joints[joint].idx_q] = value
        pin.forwardKinematics(model, data, q)
        centres = [data.oMi[i].act(model.inertias[i].lever) for i in jaws]
        return float(np.mean([np.linalg.norm(a - b) for k, a in enumerate(centres) for b in centres[k + 1 :]]))

    if spread(farther) < spread(nearer_zero) - SPREAD_TOLERANCE:
        return farther, nearer_zero
    return nearer_zero, farther


def gripper_opening(kinematics: RobotKinematics, arm_index: int) -> float | None:
    """How far the arm's gripper opens (m), or None when the arm has none."""
    arm = kinematics.spec.arms[arm_index]
    if arm.gripper is None:
        return None
    model = kinematics.model
    data = model.createData()
    tcp = frame_id(model, arm.tcp_frame)
    jaws = jaw_joints(model, arm.gripper.joints)

    def placements(positions: list[float]) -> tuple[pin.SE3, list[pin.SE3]]:
        q = rest_configuration(model, kinematics.spec)
        for name, value in zip(arm.joints + arm.gripper.joints, list(arm.home) + positions):
            q[model.joints[model.getJointId(name)].idx_q] = value
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        return data.oMf[tcp].copy(), [data.oMi[jaw].copy() for jaw in jaws]

    tcp_closed, jaws_closed = placements(arm.gripper.closed)
    _, jaws_open = placements(arm.gripper.open)
    opening = 0.0
    for closed, opened in zip(jaws_closed, jaws_open):
        tip = closed.actInv(tcp_closed.translation)  # the TCP point in the jaw's own frame
        opening += float(np.linalg.norm(opened.act(tip) - closed.act(tip)))
    return opening


def check_gripper_kinds(spec: RobotSpec, joint_kinds: dict[str, str], source: str) -> None:
    """A `kind` written in robot.yaml must match its joints' URDF types (a ConfigError otherwise)."""
    for index, arm in enumerate(spec.arms):
        if arm.gripper is None or arm.gripper.kind is None:
            continue
        try:
            actual = gripper_kind([joint_kinds[name] for name in arm.gripper.joints])
        except ValueError as error:
            raise ConfigError(source, f"arms[{index}].gripper.joints", str(error)) from None
        if actual != arm.gripper.kind:
            raise ConfigError(
                source,
                f"arms[{index}].gripper.kind",
                f"{arm.gripper.kind!r} does not match the URDF's joints, which make it {actual!r}; allowed: {', '.join(GRIPPER_KINDS)}",
            )
