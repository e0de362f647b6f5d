"""End-effector interfaces: TCP poses in the arm's base frame, reached by warm-started IK."""

from __future__ import annotations

import numpy as np

from uniact_adapt.interfaces.base import ArmInterface, previous_commands, register_interface
from uniact_adapt.interfaces.rotations import matrix_to_6d, matrix_to_rotvec, rotvec_to_matrix, sixd_to_matrix
from uniact_adapt.robot.kinematics import ArmKinematics
from uniact_adapt.robot.spec import ArmSpec


@register_interface
class AbsoluteEEF(ArmInterface):
    name = "abs_eef"
    summary = "absolute TCP pose: position and 6D rotation"
    frame = "arm base frame"
    rotation = "6D: first two columns of R (r11 r21 r31 r12 r22 r32)"
    relative = False

    def dimension_names(self, arm: ArmSpec) -> list[str]:
        return ["x", "y", "z", "r11", "r21", "r31", "r12", "r22", "r32"]

    def actions(self, kinematics: ArmKinematics, q_commanded: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        positions, rotations = kinematics.fk_many(q_commanded)
        return np.hstack([positions, np.stack([matrix_to_6d(r) for r in rotations])])

    def joint_target(self, kinematics: ArmKinematics, action: np.ndarray, q_previous: np.ndarray) -> tuple[np.ndarray, bool]:
        result = kinematics.ik(action[:3], sixd_to_matrix(action[3:9]), q_previous)
        return result.q, result.converged


@register_interface
class RelativeEEF(ArmInterface):
    name = "rel_eef"
    summary = "TCP motion since the previous commanded pose: translation and rotation vector"
    frame = "arm base frame (p' = p + dp, R' = exp(dr) R)"
    rotation = "rotation vector (axis * angle, rad) of R' R^T"
    relative = True

    def dimension_names(self, arm: ArmSpec) -> list[str]:
        return ["dx", "dy", "dz", "drx", "dry", "drz"]

    def actions(self, kinematics: ArmKinematics, q_commanded: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        positions, rotations = kinematics.fk_many(q_commanded)
        prev_positions, prev_rotations = kinematics.fk_many(previous_commands(q_commanded, q_start))
        deltas = [matrix_to_rotvec(r @ r_prev.T) for r, r_prev in zip(rotations, prev_rotations)]
        return np.hstack([positions - prev_positions, np.stack(deltas)])

    def joint_target(self, kinematics: ArmKinematics, action: np.ndarray, q_previous: np.ndarray) -> tuple[np.ndarray, bool]:
        position, rotation = kinematics.fk(q_previous)
        result = kinematics.ik(position + action[:3], rotvec_to_matrix(action[3:6]) @ rotation, q_previous)
        return result.q, result.converged
