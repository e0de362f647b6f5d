"""The feature mapping of a robot workspace (`features.yaml`): where a LeRobot dataset keeps each input.

Defaults are the keys `uniact-adapt collect` writes; for a dataset recorded elsewhere, edit the
keys to the ones its `meta/info.json` lists.
"""

from __future__ import annotations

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

    @classmethod
    def default_for(cls, camera_names: list[str]) -> "FeatureMapping":
        return cls(cameras={name: CAMERA_KEY_PREFIX + name for name in camera_names})
