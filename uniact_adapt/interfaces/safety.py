"""The safety envelope every joint command passes through, whatever the interface."""

from __future__ import annotations

import numpy as np

from uniact_adapt.robot.spec import RobotSpec


class SafetyEnvelope:
    """Clamp a joint target to at most `max_speed / control_rate` away from the previous
    command, then into the joint limits. Works on all arm joints of a robot, arms concatenated."""

    def __init__(self, spec: RobotSpec):
        self.lower = np.concatenate([arm.lower for arm in spec.arms])
        self.upper = np.concatenate([arm.upper for arm in spec.arms])
        self.max_step = np.concatenate([arm.max_speed for arm in spec.arms]) / spec.control_rate_hz

    def clamp(self, q_target: np.ndarray, q_previous: np.ndarray) -> np.ndarray:
        step = np.clip(np.asarray(q_target) - q_previous, -self.max_step, self.max_step)
        return np.clip(q_previous + step, self.lower, self.upper)

    def violations(self, q_target: np.ndarray, q_previous: np.ndarray) -> np.ndarray:
        """Which joints the envelope would change (for diagnostics and tests)."""
        return np.abs(self.clamp(q_target, q_previous) - q_target) > 1e-12
