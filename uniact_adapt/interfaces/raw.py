"""The `raw` interface: a dataset's own action vector, for action spaces with no kinematic conversion here.

A raw head predicts whatever vector the dataset's action feature holds, in the names its
`meta/info.json` lists and in its own units; nothing turns it into joint commands, so it has no
URDF, no IK and no simulator. The safety envelope applies what it can without knowing what a
dimension means: a non-finite action is refused (NonFiniteActionError: there is no safe command
to hold, a held velocity would keep moving), and each dimension is clipped to the range the
training actions covered, widened on each side by `BOUNDS_MARGIN` of that range. The bounds are
measured at training and stored in the head checkpoint's JSON.
"""

from __future__ import annotations

import math

import numpy as np
import pydantic

from uniact_adapt.config import StrictModel
from uniact_adapt.interfaces.safety import require_finite
from uniact_adapt.robot.spec import RAW_INTERFACE

# Fraction of each dimension's range (max - min over the training actions) added below and above it.
BOUNDS_MARGIN = 0.05


class ActionBounds(StrictModel):
    """Per-dimension limits of a raw head's actions, as its checkpoint stores them."""

    lower: list[float] = pydantic.Field(min_length=1)
    upper: list[float] = pydantic.Field(min_length=1)
    margin: float = pydantic.Field(ge=0.0)  # the fraction of the measured range added on each side

    @pydantic.model_validator(mode="after")
    def _ordered(self) -> ActionBounds:
        if len(self.lower) != len(self.upper):
            raise ValueError(f"lower has {len(self.lower)} values, upper {len(self.upper)}")
        if not all(math.isfinite(v) for v in self.lower + self.upper):
            raise ValueError("bounds must be finite numbers")
        bad = [i for i, (low, high) in enumerate(zip(self.lower, self.upper)) if low > high]
        if bad:
            raise ValueError(f"lower is above upper at dimension(s) {', '.join(map(str, bad))}")
        return self

    @classmethod
    def measured(cls, actions: np.ndarray, margin: float = BOUNDS_MARGIN) -> ActionBounds:
        """min/max over (N, A) actions, each widened by `margin` of its range on both sides."""
        low, high = np.min(actions, axis=0), np.max(actions, axis=0)
        pad = margin * (high - low)
        return cls(lower=(low - pad).tolist(), upper=(high + pad).tolist(), margin=margin)


class RawInterface:
    """The dataset's action vector as it stands: names from the dataset, bounds from its actions."""

    name = RAW_INTERFACE
    relative = False
    gripper_indices: list[int] = []  # no dimension is known to be a gripper opening
    proprio_gripper_columns: list[int] = []  # the state is the dataset's as it stands

    def __init__(self, action_names: list[str], bounds: ActionBounds):
        if len(bounds.lower) != len(action_names):
            raise ValueError(f"{len(action_names)} action names but bounds for {len(bounds.lower)} dimensions")
        self.action_names = list(action_names)
        self.action_dim = len(action_names)
        self.bounds = bounds
        self._lower, self._upper = np.array(bounds.lower), np.array(bounds.upper)

    def safe_action(self, action: np.ndarray) -> np.ndarray:
        """The action clipped into the bounds; NonFiniteActionError naming the non-finite dimensions."""
        action = np.asarray(action, dtype=float)
        if action.shape != (self.action_dim,):
            raise ValueError(f"action has shape {action.shape}, interface raw expects ({self.action_dim},)")
        return np.clip(require_finite(action, "raw action", self.action_names), self._lower, self._upper)
