"""The step loop that head training and pretraining share: one optimizer step at a time, a log row
every `log_every` steps and at the end, a checkpoint every `checkpoint_every` steps, and a
progress bar. What a step does, what a row holds and how a checkpoint is written belong to the
caller; the cadence, which a resumed run must keep exactly, lives here once."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from uniact_adapt.training.memory import retain_freed_memory


@dataclass(frozen=True)
class StepCadence:
    total_steps: int
    log_every: int
    checkpoint_every: int

    def logs_after(self, step: int) -> bool:
        return step % self.log_every == 0 or step == self.total_steps

    def checkpoints_after(self, step: int) -> bool:
        """Mid-run checkpoints only: the caller saves the final state itself, after the loop."""
        return step % self.checkpoint_every == 0 and step < self.total_steps


def run_steps(
    step: int,
    cadence: StepCadence,
    train_step: Callable[[int], None],
    log: Callable[[int], dict[str, str]],
    checkpoint: Callable[[int], None],
    *,
    description: str,
    show_progress: bool,
) -> int:
    """Steps from `step` to `cadence.total_steps`: train_step(step) before each increment, then
    log(step) on a logging step (it returns the progress bar's postfix) and checkpoint(step) on a
    checkpoint step. Returns the step reached; an exception from a callback ends the loop there."""
    from tqdm.auto import tqdm

    # Every step frees and allocates the same activations again: keep them mapped.
    retain_freed_memory()
    bar = tqdm(total=cadence.total_steps, initial=step, desc=description, unit="step", disable=not show_progress)
    try:
        while step < cadence.total_steps:
            train_step(step)
            step += 1
            if cadence.logs_after(step):
                bar.set_postfix(log(step))
            bar.update(1)
            if cadence.checkpoints_after(step):
                checkpoint(step)
    finally:
        bar.close()
    return step
