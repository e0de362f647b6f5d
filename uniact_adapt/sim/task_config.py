"""The eval task config of a robot workspace (`task.yaml`): which task `collect` and `eval` run."""

from __future__ import annotations

import pydantic

from uniact_adapt.config import StrictModel


class TaskConfig(StrictModel):
    # A task name from `uniact_adapt.sim.tasks` (e.g. stack_cube); checked when the task is built.
    task: str = pydantic.Field(min_length=1)
    variant: str = "easy"
    episodes: pydantic.PositiveInt = 50
    seed: int = 0
