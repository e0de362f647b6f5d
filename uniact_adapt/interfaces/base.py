"""What a control interface is: an action layout plus two exact conversions.

An arm interface turns a recorded trajectory of *commanded* joint positions into actions, and an
action back into the next joint command. Relative interfaces are relative to the previous
*commanded* target (never the measured state: position control lags, and deltas on measured
joints drift). The gripper dimension is the same for every interface (an absolute opening, 0 =
closed, 1 = open) and is handled by `RobotInterface`, not here.

A new interface is a module in this package with a `@register_interface` class; nothing else changes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from uniact_adapt.registry import Registry
from uniact_adapt.robot.kinematics import ArmKinematics
from uniact_adapt.robot.spec import ArmSpec


class ArmInterface(ABC):
    name: ClassVar[str]
    summary: ClassVar[str]
    # Frame and rotation representation, stated in `uniact-adapt interfaces` and docs/interfaces.md.
    frame: ClassVar[str]
    rotation: ClassVar[str]
    relative: ClassVar[bool]

    @abstractmethod
    def dimension_names(self, arm: ArmSpec) -> list[str]:
        """Names of the arm dimensions (the gripper dimension is appended by RobotInterface)."""

    @abstractmethod
    def actions(self, kinematics: ArmKinematics, q_commanded: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        """(T, dof) commanded joint targets → (T, D) actions; q_start is the command before the first tick."""

    @abstractmethod
    def joint_target(self, kinematics: ArmKinematics, action: np.ndarray, q_previous: np.ndarray) -> tuple[np.ndarray, bool]:
        """One action → the joint target it asks for, and whether it was reachable (IK converged)."""


# Listed joint space first, absolute before relative, in messages, help and docs.
_INTERFACES: Registry[type[ArmInterface]] = Registry(
    "interface", package="uniact_adapt.interfaces", order=lambda cls: (cls.frame != "joint space", cls.relative)
)
register_interface = _INTERFACES.register


def arm_interface_names() -> list[str]:
    return _INTERFACES.names()


def arm_interface(name: str) -> ArmInterface:
    return _INTERFACES[name]()


def previous_commands(q_commanded: np.ndarray, q_start: np.ndarray) -> np.ndarray:
    """For each tick, the command that was in force before it."""
    return np.vstack([np.asarray(q_start, dtype=float)[None], np.asarray(q_commanded, dtype=float)[:-1]])
