"""Joint-space interfaces: absolute targets and per-tick deltas on the commanded target."""

from __future__ import annotations

import numpy as np

from uniact_adapt.interfaces.base import ArmInterface, previous_commands, register_interface
from uniact_adapt.robot.kinematics import ArmKinematics
from uniact_adapt.robot.spec import ArmSpec


@register_interface
class AbsoluteJoint(ArmInterface):
    name = "abs_joint"
    summary = "absolute joint position targets"
    frame = "joint space"
    rotation = "none"
    relative = False

    def dimension_names(self, arm: ArmSpec) -> list[str]:
        return list(arm.joints)

    def actions(self, kinematics: ArmKinematics, q_commanded: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        return np.asarray(q_commanded, dtype=float).copy()

    def joint_target(self, kinematics: ArmKinematics, action: np.ndarray, q_previous: np.ndarray) -> tuple[np.ndarray, bool]:
        return np.asarray(action, dtype=float).copy(), True


@register_interface
class RelativeJoint(ArmInterface):
    name = "rel_joint"
    summary = "joint position change since the previous commanded target"
    frame = "joint space"
    rotation = "none"
    relative = True

    def dimension_names(self, arm: ArmSpec) -> list[str]:
        return [f"d_{joint}" for joint in arm.joints]

    def actions(self, kinematics: ArmKinematics, q_commanded: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        return np.asarray(q_commanded, dtype=float) - previous_commands(q_commanded, q_start)

    def joint_target(self, kinematics: ArmKinematics, action: np.ndarray, q_previous: np.ndarray) -> tuple[np.ndarray, bool]:
        return np.asarray(q_previous, dtype=float) + np.asarray(action, dtype=float), True
