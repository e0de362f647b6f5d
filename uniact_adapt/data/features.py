"""The feature mapping of a robot workspace (`features.yaml`): where a LeRobot dataset keeps each input.

Defaults are the keys `uniact-adapt collect` writes; for a dataset recorded elsewhere, edit the
keys to the ones its `meta/info.json` lists. A dataset recorded in other names, order or units
(a LeRobot follower's `shoulder_pan.pos` in degrees, its gripper from 0 to 100) maps each of our
dimensions from one of its named dimensions with `state_dimensions` / `action_dimensions`:
ours = recorded × scale + offset.
"""

from __future__ import annotations

import math

import pydantic

from uniact_adapt.config import StrictModel

# `collect` records camera <name> as the feature CAMERA_KEY_PREFIX + <name>.
CAMERA_KEY_PREFIX = "observation.images."
DEGREES = math.pi / 180  # the scale of a dimension recorded in degrees


class DimensionMapping(StrictModel):
    """One of our dimensions from the dataset's dimension `name`: ours = recorded × scale + offset."""

    name: str = pydantic.Field(min_length=1)
    scale: float = 1.0
    offset: float = 0.0

    @pydantic.model_validator(mode="after")
    def _usable(self) -> DimensionMapping:
        if not (math.isfinite(self.scale) and math.isfinite(self.offset)) or self.scale == 0:
            raise ValueError("scale must be a finite non-zero number and offset finite")
        return self


class FeatureMapping(StrictModel):
    # Robot-spec camera name → dataset video/image key.
    cameras: dict[str, str]
    # Proprio vector (arm joint positions then gripper openings, arms in spec order).
    state: str = "observation.state"
    # Action vector in the workspace's interface layout.
    action: str = "action"
    # The dataset's values for a closed and an open gripper, in action and state alike; they are
    # mapped to the interface's 0 (closed) and 1 (open), e.g. [0, 100] for a percentage.
    gripper_range: tuple[float, float] = (0.0, 1.0)
    # One entry per dimension of ours, in our order (state: arm joints in rad, then one gripper
    # opening per arm, 0 closed to 1 open; action: the interface's, `uniact-adapt interfaces`);
    # unset, the dataset's vector is ours as it stands.
    state_dimensions: list[DimensionMapping] | None = None
    action_dimensions: list[DimensionMapping] | None = None

    @pydantic.model_validator(mode="after")
    def _one_gripper_conversion(self) -> FeatureMapping:
        if (self.state_dimensions or self.action_dimensions) and tuple(self.gripper_range) != (0.0, 1.0):
            raise ValueError(
                "with state_dimensions or action_dimensions, convert the gripper with its entry's scale and offset "
                "(0-100 to 0-1: scale 0.01), not gripper_range"
            )
        return self

    @pydantic.field_validator("gripper_range")
    @classmethod
    def _distinct_finite(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not all(math.isfinite(v) for v in value) or value[0] == value[1]:
            raise ValueError("needs two different finite numbers: [closed, open]")
        return value

    def gripper_opening(self, recorded):
        """Recorded gripper values (a number or an array) as interface openings (0 = closed, 1 = open)."""
        closed, opened = self.gripper_range
        return (recorded - closed) / (opened - closed)

    @classmethod
    def default_for(cls, camera_names: list[str]) -> FeatureMapping:
        return cls(cameras={name: CAMERA_KEY_PREFIX + name for name in camera_names})
