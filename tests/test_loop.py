"""The step loop head training and pretraining share."""

from __future__ import annotations

import pytest

from uniact_adapt.training.loop import StepCadence, run_steps


def run_and_record(start: int, cadence: StepCadence, fail_at: int | None = None) -> tuple[int, list]:
    events = []

    def train_step(step: int) -> None:
        if step == fail_at:
            raise RuntimeError("non-finite")
        events.append(("step", step))

    def log(step: int) -> dict[str, str]:
        events.append(("log", step))
        return {"loss": "0"}

    reached = run_steps(
        start, cadence, train_step, log, lambda step: events.append(("checkpoint", step)), description="t", show_progress=False
    )
    return reached, events


def test_logs_on_the_cadence_and_at_the_end_and_checkpoints_only_mid_run():
    reached, events = run_and_record(0, StepCadence(total_steps=7, log_every=3, checkpoint_every=2))
    assert reached == 7
    assert [e for e in events if e[0] == "step"] == [("step", s) for s in range(7)]
    assert [s for kind, s in events if kind == "log"] == [3, 6, 7]
    assert [s for kind, s in events if kind == "checkpoint"] == [2, 4, 6]  # step 7 is the caller's final save
    assert events.index(("log", 3)) == events.index(("step", 2)) + 1  # a row follows the step that completes it


def test_a_resumed_loop_keeps_the_cadence_of_an_unbroken_one():
    cadence = StepCadence(total_steps=10, log_every=4, checkpoint_every=4)
    _, whole = run_and_record(0, cadence)
    reached, resumed = run_and_record(4, cadence)
    assert reached == 10
    assert resumed == whole[whole.index(("checkpoint", 4)) + 1 :]
    assert run_and_record(10, cadence) == (10, [])


def test_an_error_in_a_step_ends_the_loop_before_that_step_counts():
    events = []
    with pytest.raises(RuntimeError, match="non-finite"):
        run_steps(
            0,
            StepCadence(total_steps=5, log_every=1, checkpoint_every=1),
            lambda step: (_ for _ in ()).throw(RuntimeError("non-finite")) if step == 2 else events.append(step),
            lambda step: {},
            lambda step: events.append(("checkpoint", step)),
            description="t",
            show_progress=False,
        )
    assert events == [0, ("checkpoint", 1), 1, ("checkpoint", 2)]
