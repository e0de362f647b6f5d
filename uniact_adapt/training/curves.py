"""Learning curves of a training run (head training, pretraining): `<stem>.csv`, one row per logging
interval, and `<stem>.png`, the train and validation losses on a log scale."""

from __future__ import annotations

import csv
from pathlib import Path

from uniact_adapt.config import write_file_atomic, write_text_atomic


def write_curves(folder: Path, rows: list[dict], stem: str = "curves") -> None:
    """<stem>.csv and <stem>.png: train loss (smoothed per logging interval) and validation loss."""
    if not rows:
        return
    lines = [",".join(rows[0].keys())] + [",".join("" if v is None else f"{v}" for v in row.values()) for row in rows]
    write_text_atomic(folder / f"{stem}.csv", "\n".join(lines) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6, 4))
    steps = [r["step"] for r in rows]
    axis.plot(steps, [r["train_loss"] for r in rows], label="train")
    validation = [(r["step"], r["validation_loss"]) for r in rows if r["validation_loss"] is not None]
    if validation:
        axis.plot(*zip(*validation), "o-", label="validation")
    axis.set_xlabel("step")
    axis.set_ylabel("masked Huber loss (normalized actions)")
    axis.set_yscale("log")
    axis.legend()
    figure.tight_layout()
    try:
        write_file_atomic(folder / f"{stem}.png", lambda tmp: figure.savefig(tmp, format="png", dpi=100))
    finally:
        plt.close(figure)


def read_curves(path: Path) -> list[dict]:
    """The rows of a `<stem>.csv` written by `write_curves` (none when it does not exist), for a resumed run."""
    if not path.is_file():
        return []
    with open(path) as handle:
        return [{k: (None if v == "" else (int(v) if k == "step" else float(v))) for k, v in row.items()} for row in csv.DictReader(handle)]
