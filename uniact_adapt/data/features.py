"""The feature mapping of a robot workspace (`features.yaml`): where a LeRobot dataset keeps each input.

Defaults are the keys `uniact-adapt collect` writes; for a dataset recorded elsewhere, edit the
keys to the ones its `meta/info.json` lists. A dataset recorded in other names, order or units
(a LeRobot follower's `shoulder_pan.pos` in degrees, its gripper from 0 to 100) maps each of our
dimensions from one of its named dimensions with `state_dimensions` / `action_dimensions`:
ours = recorded × scale + offset. The conversion both ways (training reads the dataset's vectors
as ours, an exported policy writes its joint command back in the robot's names, order and units)
is here: `dimensions_as_ours`, `ours_as_dimensions` and FeatureMapping's `state_as_ours` /
`state_as_recorded`.
"""

from __future__ import annotations

import math

import numpy as np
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


def dimensions_as_ours(values, dimensions: list[DimensionMapping], names: list[str]) -> np.ndarray:
    """Vectors (..., len(names)) recorded with the dimensions `names`, as ours (..., len(dimensions)):
    each of ours from the recorded dimension its entry names, × scale + offset."""
    names = [str(name) for name in names]
    columns = [names.index(d.name) for d in dimensions]
    scale, offset = np.array([d.scale for d in dimensions]), np.array([d.offset for d in dimensions])
    return np.asarray(values, dtype=np.float64)[..., columns] * scale + offset


def repeated_names(names) -> list[str]:
    """The names listed more than once, sorted."""
    names = [str(name) for name in names]
    return sorted({name for name in names if names.count(name) > 1})


def write_back_problem(dimensions: list[DimensionMapping], names: list[str]) -> str | None:
    """Why vectors of ours cannot be written back as `names` through these entries (each recorded
    dimension needs exactly one entry mapping it), or None when they can."""
    mapped = [d.name for d in dimensions]
    unmapped = [name for name in map(str, names) if name not in mapped]
    if unmapped:
        return f"no entry maps the recorded dimension(s) {', '.join(unmapped)}"
    twice = repeated_names(mapped)
    if twice:
        return f"more than one entry maps {', '.join(twice)}"
    return None


def ours_as_dimensions(values, dimensions: list[DimensionMapping], names: list[str]) -> np.ndarray:
    """The inverse of dimensions_as_ours: vectors of ours (..., len(dimensions)) as recorded
    (..., len(names)), each recorded dimension from the entry that maps it: (ours - offset) / scale."""
    problem = write_back_problem(dimensions, names)
    if problem is not None:
        raise ValueError(problem)
    rows = [[d.name for d in dimensions].index(name) for name in map(str, names)]
    scale, offset = np.array([dimensions[r].scale for r in rows]), np.array([dimensions[r].offset for r in rows])
    return (np.asarray(values, dtype=np.float64)[..., rows] - offset) / scale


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

    def gripper_recorded(self, openings):
        """The inverse of gripper_opening: interface openings as the dataset's gripper values."""
        closed, opened = self.gripper_range
        return closed + openings * (opened - closed)

    def state_as_ours(self, recorded, names: list[str] | None, gripper_columns: list[int]) -> np.ndarray:
        """State vectors (..., len(names)) as the dataset records them (names: its state's dimension
        names, needed with state_dimensions) in our proprio layout and units; without state_dimensions
        only the gripper columns change, by gripper_range (none by the default [0, 1])."""
        if self.state_dimensions is not None:
            return dimensions_as_ours(recorded, self.state_dimensions, names)
        values = np.array(recorded, dtype=np.float64)
        values[..., gripper_columns] = self.gripper_opening(values[..., gripper_columns])
        return values

    def state_as_recorded(self, ours, names: list[str] | None, gripper_columns: list[int]) -> np.ndarray:
        """The inverse of state_as_ours: vectors in our proprio layout (a joint command: joints in
        rad, then gripper openings) as the dataset's state records them, in its names and order."""
        if self.state_dimensions is not None:
            return ours_as_dimensions(ours, self.state_dimensions, names)
        values = np.array(ours, dtype=np.float64)
        values[..., gripper_columns] = self.gripper_recorded(values[..., gripper_columns])
        return values

    def state_write_back_problem(self, names: list[str] | None) -> str | None:
        """Why a joint command of ours cannot be written back in the recorded state `names` (those a
        head's checkpoint recorded, None if none) through this mapping, or None when it can."""
        if self.state_dimensions is None:
            if names is None:
                return None
            return f"no state_dimensions, but the head was trained with them (recorded state: {', '.join(names)}); restore them"
        if names is None:
            return (
                "state_dimensions is set, but the head recorded no state names to write its command back in "
                "(trained before they were recorded); train it again"
            )
        problem = write_back_problem(self.state_dimensions, names)
        if problem is None:
            return None
        return (
            f"state_dimensions: {problem} of the head's recorded state ({', '.join(names)}); the joint command is "
            "written back in each of them, so map each exactly once"
        )

    @classmethod
    def default_for(cls, camera_names: list[str]) -> FeatureMapping:
        return cls(cameras={name: CAMERA_KEY_PREFIX + name for name in camera_names})
