"""Action and proprio normalization, fitted on a dataset and stored inside every head checkpoint.

A head predicts normalized actions `(x - offset) / scale`; the policy de-normalizes them
automatically with the same numbers, so train and deploy cannot disagree.

Modes (per dimension):
- `mean_std` (default): offset = mean, scale = std.
- `min_max`: maps [min, max] to [-1, 1].
- `quantile`: maps [q01, q99] to [-1, 1] (robust to outliers).
Gripper dimensions are openings in [0, 1] in every interface; they always map [0, 1] to [-1, 1]
whatever the mode, so a gripper that barely moves in the demos cannot blow up. A dimension whose
scale falls below `SCALE_FLOOR` (nearly constant in the data, e.g. a joint the task never uses)
gets the floor instead, with a warning naming it. Proprio gets a larger floor,
`PROPRIO_SCALE_FLOOR`: a measured joint the demos hold still still jitters by a few mrad under
contact and tracking at run time, and a 1 mrad scale would turn that jitter into several standard
deviations of input the head never saw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
import pydantic
import torch

from uniact_adapt.config import StrictModel
from uniact_adapt.errors import UniactError

NormalizationMode = Literal["mean_std", "min_max", "quantile"]
MODES: tuple[str, ...] = ("mean_std", "min_max", "quantile")


def _known_mode(mode: str) -> str:
    if mode not in MODES:
        raise ValueError(f"allowed: {', '.join(MODES)}")
    return mode


# A config field naming a normalization mode (head training and pretraining recipes).
ModeField = Annotated[str, pydantic.AfterValidator(_known_mode)]
SCALE_FLOOR = 1e-3  # rad or m: below this a dimension is treated as constant
PROPRIO_SCALE_FLOOR = 1e-2  # rad or m, for measured proprio (see the module docstring)
_GRIPPER_OFFSET, _GRIPPER_SCALE = 0.5, 0.5


class Normalization(StrictModel):
    """How actions (and proprio) were normalized for training, as a head checkpoint stores it; the
    head predicts normalized actions."""

    mode: str = pydantic.Field(min_length=1)  # e.g. "mean_std"; its meaning belongs to this module
    action: dict[str, list[float]]  # statistic name → one value per action dimension
    proprio: dict[str, list[float]] = {}  # statistic name → one value per proprio dimension


@dataclass(frozen=True)
class FittedStats:
    offset: np.ndarray
    scale: np.ndarray
    floored: list[int]  # dimensions whose scale was raised to the floor
    summary: dict[str, np.ndarray]  # mean, std, min, max, q01, q99 of the data


def fit_stats(values: np.ndarray, mode: str, gripper_dims: list[int], floor: float = SCALE_FLOOR) -> FittedStats:
    """Offsets and scales of (N, D) values; no scale below `floor`."""
    if mode not in MODES:
        raise UniactError(f"normalization mode {mode!r} is not one of {', '.join(MODES)}")
    values = np.asarray(values, dtype=np.float64)
    summary = {
        "mean": values.mean(0),
        "std": values.std(0),
        "min": values.min(0),
        "max": values.max(0),
        "q01": np.quantile(values, 0.01, axis=0),
        "q99": np.quantile(values, 0.99, axis=0),
    }
    if mode == "mean_std":
        offset, scale = summary["mean"], summary["std"]
    else:
        low, high = (summary["min"], summary["max"]) if mode == "min_max" else (summary["q01"], summary["q99"])
        offset, scale = (low + high) / 2, (high - low) / 2
    offset, scale = offset.copy(), scale.copy()
    offset[gripper_dims], scale[gripper_dims] = _GRIPPER_OFFSET, _GRIPPER_SCALE
    floored = [d for d in range(values.shape[1]) if d not in gripper_dims and scale[d] < floor]
    scale[floored] = floor
    return FittedStats(offset=offset, scale=scale, floored=floored, summary=summary)


def _stats_dict(stats: FittedStats) -> dict[str, list[float]]:
    return {"offset": stats.offset.tolist(), "scale": stats.scale.tolist(), **{k: v.tolist() for k, v in stats.summary.items()}}


def fit_normalization(
    mode: str,
    actions: np.ndarray,
    action_gripper_dims: list[int],
    proprio: np.ndarray | None = None,
    proprio_gripper_dims: list[int] | None = None,
) -> tuple[Normalization, list[int]]:
    """The checkpoint's Normalization for these actions (and proprio); also the floored action dims."""
    action_stats = fit_stats(actions, mode, action_gripper_dims)
    proprio_stats = {} if proprio is None else _stats_dict(fit_stats(proprio, mode, proprio_gripper_dims or [], PROPRIO_SCALE_FLOOR))
    return Normalization(mode=mode, action=_stats_dict(action_stats), proprio=proprio_stats), action_stats.floored


class Normalizer:
    """Applies a stored Normalization to numpy arrays or torch tensors (last axis = dimensions)."""

    def __init__(self, normalization: Normalization):
        self.mode = normalization.mode
        self._action = (np.asarray(normalization.action["offset"]), np.asarray(normalization.action["scale"]))
        self._proprio = (
            (np.asarray(normalization.proprio["offset"]), np.asarray(normalization.proprio["scale"])) if normalization.proprio else None
        )

    @staticmethod
    def _apply(x, offset, scale, inverse: bool):
        if isinstance(x, torch.Tensor):
            offset = torch.as_tensor(offset, dtype=x.dtype, device=x.device)
            scale = torch.as_tensor(scale, dtype=x.dtype, device=x.device)
        return x * scale + offset if inverse else (x - offset) / scale

    def normalize_actions(self, actions):
        return self._apply(actions, *self._action, inverse=False)

    def denormalize_actions(self, normalized):
        return self._apply(normalized, *self._action, inverse=True)

    def normalize_proprio(self, proprio):
        if self._proprio is None:
            raise UniactError("this head was trained without proprio normalization statistics")
        return self._apply(proprio, *self._proprio, inverse=False)


def normalized_proprio_noise(std: float, normalization: Normalization) -> torch.Tensor | None:
    """`--proprio-noise` (rad or m) as a per-dimension std of normalized proprio; None for no noise."""
    if std <= 0 or not normalization.proprio:
        return None
    return std / torch.as_tensor(normalization.proprio["scale"], dtype=torch.float32)
