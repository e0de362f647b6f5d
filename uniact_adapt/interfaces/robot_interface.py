"""A robot's control interface: one arm interface applied to every arm, actions concatenated.

Single-arm interfaces are named after the arm interface (`abs_joint`); two-arm robots use the
`bimanual_` versions (`bimanual_abs_joint`), whose actions are [arm 0 dims, arm 0 gripper, arm 1
dims, arm 1 gripper] in the spec's arm order, dimension names prefixed with the arm name.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from uniact_adapt.errors import NonFiniteActionError
from uniact_adapt.interfaces.base import ArmInterface, arm_interface, arm_interface_names
from uniact_adapt.interfaces.safety import SafetyEnvelope, require_finite
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import RobotSpec

logger = logging.getLogger(__name__)

BIMANUAL_PREFIX = "bimanual_"
GRIPPER = "gripper"


def interface_names() -> list[str]:
    names = arm_interface_names()
    return names + [BIMANUAL_PREFIX + name for name in names]


def split_interface_name(name: str) -> tuple[ArmInterface, int]:
    """The arm interface and the number of arms an interface name stands for."""
    base, arms = (name[len(BIMANUAL_PREFIX) :], 2) if name.startswith(BIMANUAL_PREFIX) else (name, 1)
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

    @property
    def proprio_size(self) -> int:
        """Proprio layout of every robot: arm joint positions, arms concatenated, then one gripper opening per arm."""
        return sum(arm.dof for arm in self.spec.arms) + len(self.spec.arms)

    @property
    def proprio_gripper_columns(self) -> list[int]:
        """Where the proprio vector holds the gripper openings: its last entry per arm."""
        return list(range(self.proprio_size - len(self.spec.arms), self.proprio_size))

    def relabel(self, kinematics: RobotKinematics, q_commanded: np.ndarray, gripper: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        """Recorded commands → actions of this interface.

        q_commanded: (T, total arm dof) commanded targets, arms concatenated; gripper: (T, arms)
        commanded openings; q_start: the command in force before the first tick.
        """
        q_commanded = np.asarray(q_commanded, dtype=float)
        gripper = np.asarray(gripper, dtype=float).reshape(len(q_commanded), len(self.spec.arms))
        actions = np.zeros((len(q_commanded), self.action_dim))
        for a, arm in enumerate(self.layout):
            actions[:, arm.dims] = self.arm_interface.actions(
                kinematics.arms[a], q_commanded[:, arm.joints], np.asarray(q_start)[arm.joints]
            )
            actions[:, arm.gripper] = gripper[:, a]
        return actions


@dataclass(frozen=True)
class JointCommand:
    q: np.ndarray  # arm joints, arms concatenated, after the safety envelope
    gripper: np.ndarray  # one opening in [0, 1] per arm
    reachable: bool  # False when IK did not converge for some arm
    clamped: bool  # True when the safety envelope changed the target
    # True when the action (or the joint target IK made of it) was not finite: q and gripper
    # then hold the last safe command.
    refused: bool = False


class InterfaceExecutor:
    """Turns a stream of actions into joint commands, keeping the commanded target as state.

    A non-finite action, or one whose joint target is not finite (IK), is refused: the step
    returns the last safe command with `refused=True`, logs a warning (once per executor, i.e. per
    episode in simulation) and leaves the commanded state as it was, so the next action acts
    exactly as if the refused one never came. With `strict=True` the step raises
    NonFiniteActionError instead (state unchanged too), for a real-robot loop that would rather stop.
    """

    def __init__(
        self,
        interface: RobotInterface,
        kinematics: RobotKinematics,
        q_start: np.ndarray,
        gripper_start: np.ndarray | None = None,
        strict: bool = False,
    ):
        """`gripper_start`: the openings in force before the first action (default open, as a
        simulated episode starts); held when the first action is refused."""
        self.interface = interface
        self.kinematics = kinematics
        self.envelope = SafetyEnvelope(interface.spec)
        self.strict = strict
        self._action_names = interface.action_names
        self.q_commanded = np.asarray(q_start, dtype=float).copy()
        arms = len(interface.spec.arms)
        self.gripper_commanded = np.ones(arms) if gripper_start is None else np.asarray(gripper_start, dtype=float).reshape(arms).copy()
        self._warned = False

    def step(self, action: np.ndarray) -> JointCommand:
        action = np.asarray(action, dtype=float)
        if action.shape != (self.interface.action_dim,):
            raise ValueError(f"action has shape {action.shape}, interface {self.interface.name} expects ({self.interface.action_dim},)")
        try:
            command = self._command(action)
        except NonFiniteActionError as error:
            if self.strict:
                raise
            if not self._warned:
                logger.warning("%s; holding the last safe command (later refusals are counted, not logged)", error)
                self._warned = True
            return JointCommand(
                q=self.q_commanded.copy(), gripper=self.gripper_commanded.copy(), reachable=True, clamped=False, refused=True
            )
        self.q_commanded, self.gripper_commanded = command.q.copy(), command.gripper.copy()
        return command

    def _command(self, action: np.ndarray) -> JointCommand:
        """The safe command for a finite action, else NonFiniteActionError; changes no state."""
        # Checked before IK: NaN must not reach the solver, and the message names the dimensions.
        require_finite(action, f"{self.interface.name} action", self._action_names)
        target = self.q_commanded.copy()
        reachable = True
        for a, arm in enumerate(self.interface.layout):
            target[arm.joints], ok = self.interface.arm_interface.joint_target(
                self.kinematics.arms[a], action[arm.dims], self.q_commanded[arm.joints]
            )
            reachable &= ok
        safe = self.envelope.clamp(target, self.q_commanded)
        clamped = bool(np.any(np.abs(safe - target) > 1e-9))
        gripper = self.envelope.clamp_gripper(action[self.interface.gripper_indices])
        return JointCommand(q=safe, gripper=gripper, reachable=reachable, clamped=clamped)
