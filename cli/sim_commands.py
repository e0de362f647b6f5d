"""Simulation and dataset commands: collect, replay, relabel.

The library modules are imported inside the commands: they pull in LeRobot and torch (about 4 s),
which `uniact-adapt --help` and the other commands should not wait for.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from uniact_adapt_cli.app import app


def _names(text: str | None) -> list[str] | None:
    return [n.strip() for n in text.split(",") if n.strip()] if text else None


@app.command("collect")
def collect_command(
    workspace: Path = typer.Argument(..., help="Robot workspace folder (from `uniact-adapt new-robot`)."),
    episodes: int = typer.Option(
        ..., "--episodes", min=1, help="Episodes the dataset should hold (kept episodes, counting earlier runs with --resume)."
    ),
    out: Path = typer.Option(..., "--out", help="Dataset folder to write (LeRobot v3)."),
    task: str | None = typer.Option(None, help="Task name; default: the workspace's task.yaml."),
    variant: str | None = typer.Option(None, help="Task variant, e.g. easy or hard; default: task.yaml's."),
    seed: int | None = typer.Option(
        None, min=0, help="Base seed (attempt k uses seed + k); default 0 (task.yaml's seed is for evaluation)."
    ),
    cameras: str | None = typer.Option(None, help="Cameras to record, comma-separated; default: every camera of the robot."),
    workers: int = typer.Option(1, min=1, help="Parallel simulation processes."),
    resume: bool = typer.Option(False, "--resume", help="Continue the dataset at --out after its last saved episode."),
    keep_failures: bool = typer.Option(False, "--keep-failures", help="Also keep episodes the expert failed."),
    randomize: bool = typer.Option(False, "--randomize", help="Randomize table colour, light direction and camera poses."),
    dart_noise: float | None = typer.Option(
        None,
        "--dart-noise",
        min=0.0,
        metavar="METRES",
        help="DART: execute the expert's commands plus a smooth random offset that moves the TCP this far (m, root mean "
        "square; faded out while the gripper moves) and record the expert's own actions, so the demos show how to "
        "recover; default 0.",
    ),
    video: Path | None = typer.Option(None, help="Also write the recorded episodes to this .mp4 or .gif."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Record scripted-expert demonstrations of the workspace's task as a LeRobot dataset."""
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.sim.scene import SceneConfig
    from uniact_adapt.workspace import load_workspace

    config = CollectConfig(
        episodes=episodes,
        task=task,
        variant=variant,
        seed=seed,
        cameras=_names(cameras),
        workers=workers,
        # Flags not given stay None: a resumed dataset keeps its own settings.
        keep_failures=keep_failures or None,
        scene=SceneConfig.randomized() if randomize else None,
        dart_noise=dart_noise,
    )
    report = collect(load_workspace(workspace), out, config, resume=resume, video=video, progress=True)
    if as_json:
        typer.echo(json.dumps(report.to_json()))
        return
    typer.echo(
        f"{report.dataset}: {report.episodes} episodes ({report.new_episodes} new), expert success "
        f"{report.success_rate:.1%} ({report.failures} failures in {report.attempts} attempts), {report.seconds:.0f} s"
    )
    if report.video:
        typer.echo(f"video: {report.video}")


@app.command("replay")
def replay_command(
    dataset: Path = typer.Argument(..., help="Dataset folder written by `uniact-adapt collect` or `relabel`."),
    workspace: Path = typer.Argument(..., help="Robot workspace whose interface executes the actions."),
    episodes: int | None = typer.Option(None, min=1, help="Replay only the first N episodes."),
    video: Path | None = typer.Option(None, help="Also write the replayed episodes to this .mp4 or .gif."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Execute a dataset's recorded actions in simulation and report the success rate."""
    from uniact_adapt.replay import replay
    from uniact_adapt.workspace import load_workspace

    report = replay(dataset, load_workspace(workspace), episodes=episodes, video=video, progress=True)
    if as_json:
        typer.echo(json.dumps(report.to_json()))
        return
    typer.echo(f"{report.dataset} ({report.interface}): {report.successes}/{report.episodes} episodes succeed ({report.success_rate:.1%})")
    if report.failed_episodes:
        typer.echo(f"failed episodes: {', '.join(map(str, report.failed_episodes))}")
    if report.video:
        typer.echo(f"video: {report.video}")


@app.command("relabel")
def relabel_command(
    dataset: Path = typer.Argument(..., help="Dataset folder written by `uniact-adapt collect`."),
    interface: str = typer.Option(..., "--interface", help="Interface of the new actions (see `uniact-adapt interfaces`)."),
    out: Path = typer.Option(..., "--out", help="New dataset folder."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Copy a dataset with its actions re-expressed in another control interface (exact)."""
    from uniact_adapt.data.relabel import relabel

    report = relabel(dataset, interface, out, progress=True)
    if as_json:
        typer.echo(json.dumps(report.to_json()))
        return
    typer.echo(
        f"{report.dataset}: {report.episodes} episodes, {report.frames} frames, actions {report.source_interface} -> {report.interface}"
    )
