"""The eval task config of a robot workspace (`task.yaml`): which task `collect` and `eval` run."""

from __future__ import annotations

import pydantic

from uniact_adapt.config import StrictModel


class TaskConfig(StrictModel):
    # A task name from `uniact_adapt.sim.tasks` (e.g. stack_cube); checked when the task is built.
    task: str = pydantic.Field(min_length=1)
    variant: str = "easy"
    episodes: pydantic.PositiveInt = 50
    # Eval seeds are seed, seed + 1, ...; keep them apart from the demos' seeds (collect starts at 0).
    seed: int = 100_000
    # An eval episode that has not succeeded after this many control steps fails (15 s at 20 Hz).
    max_steps: pydantic.PositiveInt = 300
