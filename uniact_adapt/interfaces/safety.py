"""The safety envelope every joint command passes through, whatever the interface.

Non-finite values never pass: clipping keeps NaN, so a NaN target would become a NaN joint
command and, kept as the commanded state, poison every later relative action. The envelope
raises `NonFiniteActionError` for them; `InterfaceExecutor` turns that into holding the last
safe command (or lets it propagate in strict mode).
"""

from __future__ import annotations

import numpy as np

from uniact_adapt.errors import NonFiniteActionError
from uniact_adapt.robot.spec import RobotSpec


def require_finite(values: np.ndarray, what: str, names: list[str] | None = None) -> np.ndarray:
    """`values` as floats; NonFiniteActionError naming the non-finite entries when there are any."""
    values = np.asarray(values, dtype=float)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        listed = ", ".join(f"{names[i] if names else i}={values.flat[i]}" for i in bad)
        raise NonFiniteActionError(f"{what} is not finite ({listed})")
    return values


class SafetyEnvelope:
    """Clamp a joint target to at most `max_speed / control_rate` away from the previous
    command, then into the joint limits. Works on all arm joints of a robot, arms concatenated."""

    def __init__(self, spec: RobotSpec):
        self.lower = np.concatenate([arm.lower for arm in spec.arms])
        self.upper = np.concatenate([arm.upper for arm in spec.arms])
        self.max_step = np.concatenate([arm.max_speed for arm in spec.arms]) / spec.control_rate_hz

    def clamp(self, q_target: np.ndarray, q_previous: np.ndarray) -> np.ndarray:
        """The safe joint command; NonFiniteActionError for a non-finite target."""
        step = np.clip(require_finite(q_target, "joint target") - q_previous, -self.max_step, self.max_step)
        return np.clip(q_previous + step, self.lower, self.upper)

    @staticmethod
    def clamp_gripper(opening: np.ndarray) -> np.ndarray:
        """Gripper openings into [0, 1]; NonFiniteActionError for a non-finite one."""
        return np.clip(require_finite(opening, "gripper opening"), 0.0, 1.0)

    def violations(self, q_target: np.ndarray, q_previous: np.ndarray) -> np.ndarray:
        """Which joints the envelope would change (for diagnostics and tests)."""
        return np.abs(self.clamp(q_target, q_previous) - q_target) > 1e-12
