"""The feature mapping of a robot workspace (`features.yaml`): where a LeRobot dataset keeps each input.

Defaults are the keys `uniact-adapt collect` writes; for a dataset recorded elsewhere, edit the
keys to the ones its `meta/info.json` lists.
"""

from __future__ import annotations

import math

import pydantic

from uniact_adapt.config import StrictModel

# `collect` records camera <name> as the feature CAMERA_KEY_PREFIX + <name>.
CAMERA_KEY_PREFIX = "observation.images."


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
