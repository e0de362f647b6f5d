"""A robot's control interface: one arm interface applied to every arm, actions concatenated.

Single-arm interfaces are named after the arm interface (`abs_joint`); two-arm robots use the
`bimanual_` versions (`bimanual_abs_joint`), whose actions are [arm 0 dims, arm 0 gripper, arm 1
dims, arm 1 gripper] in the spec's arm order, dimension names prefixed with the arm name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Importing the modules registers the built-in interfaces.
from uniact_adapt.interfaces import joint, eef  # noqa: F401  (joint first: listing order)
from uniact_adapt.interfaces.base import ArmInterface, arm_interface, arm_interface_names
from uniact_adapt.interfaces.safety import SafetyEnvelope
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import RobotSpec

BIMANUAL_PREFIX = "bimanual_"
GRIPPER = "gripper"


def interface_names() -> list[str]:
    names = arm_interface_names()
    return names + [BIMANUAL_PREFIX + name for name in names]


def split_interface_name(name: str) -> tuple[ArmInterface, int]:
    """The arm interface and the number of arms an interface name stands for."""
    base, arms = (name[len(BIMANUAL_PREFIX):], 2) if name.startswith(BIMANUAL_PREFIX) else (name, 1)
    if base not in arm_interface_names():
        raise KeyError(name)
    return arm_interface(base), arms


@dataclass(frozen=True)
class ArmLayout:
    joints: slice  # this arm's joints in the concatenated joint vector
    dims: slice  # this arm's interface dimensions in the action
    gripper: int  # index of this arm's gripper opening in the action


class RobotInterface:
    def __init__(self, name: str, spec: RobotSpec):
        """Raises KeyError for an unknown name and ValueError when the arm count does not fit."""
        self.arm_interface, arms = split_interface_name(name)
        if arms != len(spec.arms):
            fitting = [n for n in interface_names() if split_interface_name(n)[1] == len(spec.arms)]
            raise ValueError(
                f"interface {name!r} is for {arms}-arm robots but {spec.name} has {len(spec.arms)} arm(s); use one of {', '.join(fitting)}"
            )
        self.name = name
        self.spec = spec
        self.layout: list[ArmLayout] = []
        action_start = joint_start = 0
        for arm in spec.arms:
            width = len(self.arm_interface.dimension_names(arm))
            self.layout.append(
                ArmLayout(
                    joints=slice(joint_start, joint_start + arm.dof),
                    dims=slice(action_start, action_start + width),
                    gripper=action_start + width,
                )
            )
            action_start += width + 1
            joint_start += arm.dof
        self.action_dim = action_start

    @property
    def relative(self) -> bool:
        return self.arm_interface.relative

    @property
    def action_names(self) -> list[str]:
        names = []
        for arm in self.spec.arms:
            arm_names = self.arm_interface.dimension_names(arm) + [GRIPPER]
            names += [f"{arm.name}.{n}" for n in arm_names] if len(self.spec.arms) > 1 else arm_names
        return names

    @property
    def gripper_indices(self) -> list[int]:
        return [arm.gripper for arm in self.layout]

    def relabel(self, kinematics: RobotKinematics, q_commanded: np.ndarray, gripper: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        """Recorded commands → actions of this interface.

        q_commanded: (T, total arm dof) commanded targets, arms concatenated; gripper: (T, arms)
        commanded openings; q_start: the command in force before the first tick.
        """
        q_commanded = np.asarray(q_commanded, dtype=float)
        gripper = np.asarray(gripper, dtype=float).reshape(len(q_commanded), len(self.spec.arms))
        actions = np.zeros((len(q_commanded), self.action_dim))
        for a, arm in enumerate(self.layout):
            actions[:, arm.dims] = self.arm_interface.actions(kinematics.arms[a], q_commanded[:, arm.joints], np.asarray(q_start)[arm.joints])
            actions[:, arm.gripper] = gripper[:, a]
        return actions


@dataclass(frozen=True)
class JointCommand:
    q: np.ndarray  # arm joints, arms concatenated, after the safety envelope
    gripper: np.ndarray  # one opening in [0, 1] per arm
    reachable: bool  # False when IK did not converge for some arm
    clamped: bool  # True when the safety envelope changed the target


class InterfaceExecutor:
    """Turns a stream of actions into joint commands, keeping the commanded target as state."""

    def __init__(self, interface: RobotInterface, kinematics: RobotKinematics, q_start: np.ndarray):
        self.interface = interface
        self.kinematics = kinematics
        self.envelope = SafetyEnvelope(interface.spec)
        self.q_commanded = np.asarray(q_start, dtype=float).copy()

    def step(self, action: np.ndarray) -> JointCommand:
        action = np.asarray(action, dtype=float)
        if action.shape != (self.interface.action_dim,):
            raise ValueError(f"action has shape {action.shape}, interface {self.interface.name} expects ({self.interface.action_dim},)")
        target = self.q_commanded.copy()
        reachable = True
        for a, arm in enumerate(self.interface.layout):
            target[arm.joints], ok = self.interface.arm_interface.joint_target(
                self.kinematics.arms[a], action[arm.dims], self.q_commanded[arm.joints]
            )
            reachable &= ok
        safe = self.envelope.clamp(target, self.q_commanded)
        clamped = bool(np.any(np.abs(safe - target) > 1e-9))
        self.q_commanded = safe
        gripper = np.clip(action[self.interface.gripper_indices], 0.0, 1.0)
        return JointCommand(q=safe.copy(), gripper=gripper, reachable=reachable, clamped=clamped)
