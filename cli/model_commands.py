"""`uniact-adapt info`: what an extractor or head checkpoint contains."""

from __future__ import annotations

import json
from pathlib import Path

import typer
import yaml

from uniact_adapt_cli.app import app


@app.command("info")
def info(
    path: Path = typer.Argument(
        ..., help="basemodel.pt, an official head .pt, a weights .safetensors, or a head checkpoint folder / head file"
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of text."),
) -> None:
    """Show what a checkpoint holds: tensors, parameters and the key check of an extractor;
    robot, interface, actions, chunk and extractor identity of each head."""
    # Imported here so that other commands start without loading torch and transformers.
    from uniact_adapt.heads.checkpoint import describe_head_checkpoint, is_head_checkpoint
    from uniact_adapt.heads.official import describe_extractor_checkpoint

    description = describe_head_checkpoint(path) if is_head_checkpoint(path) else describe_extractor_checkpoint(path)
    typer.echo(json.dumps(description, indent=2) if as_json else yaml.safe_dump(description, sort_keys=False, width=100))
