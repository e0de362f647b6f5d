"""The eval task config of a robot workspace (`task.yaml`): which task `collect` and `eval` run."""

from __future__ import annotations

import math
from typing import Annotated

import pydantic

from uniact_adapt.config import StrictModel

Range = Annotated[list[float], pydantic.Field(min_length=2, max_length=2)]


class RegionConfig(StrictModel):
    """A rectangle of the table, world x and y ranges of object centres (m)."""

    x: Range
    y: Range

    @pydantic.model_validator(mode="after")
    def _ordered(self) -> RegionConfig:
        for axis in ("x", "y"):
            low, high = getattr(self, axis)
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ValueError(f"{axis} must be two finite numbers, the lower first; got {[low, high]}")
        return self


class TaskConfig(StrictModel):
    # A task name from `uniact_adapt.sim.tasks` (e.g. stack_cube); checked when the task is built.
    task: str = pydantic.Field(min_length=1)
    variant: str = "easy"
    episodes: pydantic.PositiveInt = 50
    # Eval seeds are seed, seed + 1, ...; keep them apart from the demos' seeds (collect starts at 0).
    seed: int = 100_000
    # An eval episode that has not succeeded after this many control steps fails (15 s at 20 Hz).
    max_steps: pydantic.PositiveInt = 300
    # Where one-arm tabletop tasks put their objects. Left out, it is computed from the arm's
    # geometry whenever a task is built (seconds); `new-robot` writes the computed one here, and
    # `uniact-adapt check` shows what the arm reaches. The templates keep the regions their
    # benchmarks were measured with.
    object_region: RegionConfig | None = None
    # `collect`'s --dart-noise when it is not given (m at the TCP; see uniact_adapt.collect):
    # new-robot writes the toolkit's default for one-arm robots, left out it is 0 (plain demos).
    dart_noise: pydantic.NonNegativeFloat = 0.0
