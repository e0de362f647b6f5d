"""`uniact-adapt pretrain`: pretrain uniact-mini from a recipe, and ship it into the package."""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer

from uniact_adapt_cli.app import app


@app.command("pretrain")
def pretrain_command(
    config: Path = typer.Option(..., help="Pretraining recipe (YAML), e.g. configs/pretrain/uniact-mini.yaml."),
    resume: bool = typer.Option(
        False, "--resume", help="Continue the run saved in the recipe's `out` exactly (or redo the end of a finished one)."
    ),
    ship: bool = typer.Option(
        False, "--ship", help="At the end, install the extractor as the embedded uniact-mini (weights, config, card, pretraining heads)."
    ),
    ship_dir: Path | None = typer.Option(None, help="Folder to ship into (default: the package's extractors/embedded)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Pretrain extractor, codebook and vision backbone on several domains (one head each), then write the model card."""
    # Before torch loads OpenMP (libgomp): its threads spin ~300K rounds waiting for each other, so on
    # a machine that also runs other work a 2-thread step waits for a descheduled peer. Measured with
    # another process busy on one of the 2 cores: 5.0 s per step by default, 0.69 s with a short spin
    # (and 0.75 s with no spin, OMP_WAIT_POLICY=PASSIVE, which costs 25% on an idle machine; the short
    # spin costs nothing there: 237 vs 230 ms).
    os.environ.setdefault("GOMP_SPINCOUNT", "20000")
    from uniact_adapt.extractors.registry import EMBEDDED_DIR
    from uniact_adapt.pretraining.card import ship as ship_run
    from uniact_adapt.pretraining.config import load_pretrain_config
    from uniact_adapt.pretraining.trainer import pretrain

    recipe = load_pretrain_config(config)
    result = pretrain(recipe, config, resume=resume, progress=not as_json)
    if result is None:  # not the main process of a multi-process launch
        return
    report = ship_run(recipe.out, ship_dir or EMBEDDED_DIR) if ship else None
    if as_json:
        typer.echo(json.dumps({**result.to_json(), "shipped": report.to_json() if report else None}))
        return
    typer.echo(
        f"pretrained {result.steps} steps in {result.train_seconds / 60:.1f} min on {result.frames} frames; "
        f"held-out codebook: {result.codes_used} codes used, perplexity {result.perplexity:.1f}; card in {result.out}"
    )
    if report:
        typer.echo(
            f"shipped {report.weights} with {len(report.heads)} pretraining heads "
            f"({report.megabytes} MB, sha256 {report.weights_file_sha256[:12]}…)"
        )
        if report.previous:
            typer.echo(f"the model it replaced is kept in {report.previous}; to restore it: {report.restore}")
