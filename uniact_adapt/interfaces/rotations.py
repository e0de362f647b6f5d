"""Rotation representations that are continuous for learning.

- 6D (Zhou et al., CVPR 2019): the first two columns of the rotation matrix, column-major
  (r11, r21, r31, r12, r22, r32); decoded by Gram-Schmidt, so any 6 numbers give a rotation.
- Rotation vector (axis × angle, radians): continuous near identity, which is where per-tick
  deltas live.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def matrix_to_6d(rotation: np.ndarray) -> np.ndarray:
    return np.asarray(rotation)[:, :2].T.reshape(6)


def sixd_to_matrix(sixd: np.ndarray) -> np.ndarray:
    a, b = np.asarray(sixd, dtype=float)[:3], np.asarray(sixd, dtype=float)[3:]
    x = a / np.linalg.norm(a)
    y = b - x * (x @ b)
    y = y / np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def matrix_to_rotvec(rotation: np.ndarray) -> np.ndarray:
    return pin.log3(np.asarray(rotation, dtype=float))


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    return pin.exp3(np.asarray(rotvec, dtype=float))
