"""Checkpoint commands: `info` (what a checkpoint holds), `export` (a head as a LeRobot policy), and the universal-action tools `codes`, `play` and `explore`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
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


@app.command("export")
def export(
    workspace: Path = typer.Argument(..., help="Robot workspace folder the head was trained for."),
    head: Path = typer.Option(..., "--head", help="Head checkpoint folder (or one head's file)."),
    out: Path = typer.Option(..., "--out", help="Folder to write; LeRobot loads it with --policy.path=OUT."),
    head_name: str | None = typer.Option(None, help="Head to export when the folder holds several."),
    instruction: str = typer.Option("", help="Instruction used when LeRobot passes no task with the observation."),
    checkpoint: Path | None = typer.Option(None, help="The extractor's local checkpoint (uniact-0.5b: basemodel.pt), referenced by path."),
    processor: Path | None = typer.Option(None, help="LLaVA-OneVision processor folder for uniact-0.5b, referenced by path."),
) -> None:
    """Write a head and its workspace as a LeRobot policy folder (type `uniact`, the lerobot_policy_uniact plugin)."""
    from uniact_adapt.errors import UniactError

    try:
        from lerobot_policy_uniact.export import export_policy
    except ModuleNotFoundError:
        raise UniactError(
            "export needs the LeRobot plugin: .venv/bin/python -m pip install -e plugins/lerobot_policy_uniact (make setup installs it)"
        ) from None
    folder = export_policy(
        workspace, head, out, head_name=head_name, instruction=instruction, extractor_checkpoint=checkpoint, extractor_processor=processor
    )
    typer.echo(f"{folder}: LeRobot policy `uniact` (load with --policy.path={folder})")


@app.command("codes")
def codes(
    datasets: list[Path] = typer.Argument(..., help="LeRobot dataset folders (ours, or recorded elsewhere)."),
    extractor: str = typer.Option("uniact-mini", help="uniact-mini (embedded), uniact-0.5b (with --checkpoint) or uniact-mini-random."),
    checkpoint: Path | None = typer.Option(None, help="basemodel.pt for uniact-0.5b, or a `pretrain` run folder for uniact-mini."),
    processor: Path | None = typer.Option(None, help="LLaVA-OneVision processor folder for uniact-0.5b."),
    camera: str = typer.Option("observation.images.primary", help="The dataset key of the camera the extractor sees."),
    out: Path | None = typer.Option(None, help="Also write codes.json and the JS heat map codes-js.png here."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Which universal actions the frozen extractor picks per dataset and task: code histograms,
    perplexity, most used codes, and the JS divergence between every two (robot, task) groups."""
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.universal_actions import code_report, write_report

    report = code_report(load_extractor(extractor, checkpoint, processor), datasets, camera)
    written = write_report(report, out) if out is not None else []
    if as_json:
        typer.echo(json.dumps(report.to_json() | {"files": [str(p) for p in written]}))
        return
    typer.echo(report.table())
    for path in written:
        typer.echo(f"wrote {path}")


@app.command("play")
def play(
    workspace: Path = typer.Argument(..., help="Robot workspace folder."),
    codes: str | None = typer.Option(
        None, "--codes", help="Universal actions to execute in order, comma-separated (0-255), e.g. 17,17,42."
    ),
    interactive: bool = typer.Option(False, "--interactive", help="Choose each next code at the keyboard instead of --codes."),
    head: Path = typer.Option(..., "--head", help="Head checkpoint folder (or one head's file) that decodes them."),
    head_name: str | None = typer.Option(None, help="Which head of the folder (default ROBOT_INTERFACE)."),
    steps_per_code: int = typer.Option(1, min=1, help="Control steps each code is held for."),
    seed: int | None = typer.Option(None, min=0, help="Scene seed (default: task.yaml's)."),
    video: Path | None = typer.Option(None, help="Write the cameras the head reads to this .mp4 or .gif."),
    out: Path | None = typer.Option(
        None, help="With --interactive, the folder for play-current.png, the cameras' view after each code (default: WORKSPACE/play)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (with --interactive, as the last line)."),
) -> None:
    """Execute chosen universal actions with a head in the PyBullet scene, bypassing the
    extractor's choice: a listed sequence (--codes) or one code at a time from the keyboard
    (--interactive); prints where the TCP went per code."""
    import sys

    from uniact_adapt.errors import UniactError
    from uniact_adapt.play import parse_codes, play_codes
    from uniact_adapt.play_interactive import play_interactive
    from uniact_adapt.policy import Policy

    if interactive == (codes is not None):
        raise UniactError("play: give exactly one of --codes CODES and --interactive")
    chosen = None if interactive else parse_codes(codes)  # before anything loads: a typo fails fast
    policy = Policy.load(workspace, head, head_name=head_name)
    if chosen is None:
        out = out or workspace / "play"
        report = play_interactive(policy, sys.stdin, sys.stdout, out, seed=seed, steps_per_code=steps_per_code, video=video)
    else:
        report = play_codes(policy, chosen, seed=seed, steps_per_code=steps_per_code, video=video)
    if as_json:
        typer.echo(json.dumps(report.to_json()))
        return
    for step in report.codes:
        moved = np.subtract(step.tcp_end, step.tcp_start)
        typer.echo(f"code {step.code:3d}: TCP moved {np.round(moved, 3).tolist()} m (base frame), gripper {step.gripper_end:.2f}")
    if report.video:
        typer.echo(f"video: {report.video}")


@app.command("explore")
def explore(
    robots: str = typer.Option(
        ..., "--robots", help="Robots whose heads decode the codes, comma-separated (at least two), e.g. panda,ur5,xarm6."
    ),
    codes: str = typer.Option("all", "--codes", help="all, or the codes to play, comma-separated (0-255)."),
    heads: Path | None = typer.Option(
        None, "--heads", help="Head folder holding ROBOT_INTERFACE heads (default: uniact-mini's pretraining heads)."
    ),
    out: Path = typer.Option(..., "--out", help="Folder for the robots' workspaces, explore.json and contact-sheet.png."),
    steps_per_code: int = typer.Option(10, min=1, help="Control steps each code is held for, from the same start."),
    seed: int | None = typer.Option(None, min=0, help="Scene seed of every robot (default: the first workspace's task.yaml)."),
    angle: float = typer.Option(
        45.0, min=0.0, max=180.0, help="A code is consistent when every two robots' TCP directions lie within this (degrees)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Play each code from the same start on several robots and compare where their TCPs go: the
    fraction of codes whose directions agree (the paper's consistency claim) and a contact sheet."""
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.extractors.registry import EMBEDDED_HEADS
    from uniact_adapt.play import explore_codes, parse_codes, robot_policies

    chosen = parse_codes(codes, allow_all=True)
    policies = robot_policies([r.strip() for r in robots.split(",") if r.strip()], heads or EMBEDDED_HEADS, out / "workspaces")
    report = explore_codes(policies, chosen, steps_per_code=steps_per_code, seed=seed, angle_deg=angle, out=out)
    write_text_atomic(out / "explore.json", json.dumps(report.to_json(), indent=2) + "\n")
    if as_json:
        typer.echo(json.dumps(report.to_json()))
        return
    typer.echo(
        f"{sum(report.consistent.values())} of {len(report.codes)} codes consistent across {', '.join(report.robots)} "
        f"({report.consistent_fraction:.0%}; directions within {report.angle_deg:g} degrees)"
    )
    typer.echo(f"contact sheet: {report.contact_sheet}; details: {out / 'explore.json'}")
