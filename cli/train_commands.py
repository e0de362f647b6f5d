"""Head adaptation commands: train and eval."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from uniact_adapt_cli.app import app


@app.command("train")
def train_command(
    workspace: Path = typer.Argument(..., help="Robot workspace folder (from `uniact-adapt new-robot`)."),
    dataset: Path = typer.Option(..., help="LeRobot v3 dataset folder (from `collect`, or keys mapped in features.yaml)."),
    out: Path | None = typer.Option(None, help="Head checkpoint folder (default: WORKSPACE/heads)."),
    extractor: str = typer.Option("uniact-mini", help="uniact-mini (embedded), uniact-0.5b (with --checkpoint) or uniact-mini-random."),
    checkpoint: Path | None = typer.Option(
        None, help="basemodel.pt of the official UniAct-0.5B, or a `pretrain` run folder for uniact-mini."
    ),
    processor: Path | None = typer.Option(None, help="Folder of the LLaVA-OneVision processor files (uniact-0.5b)."),
    steps: int | None = typer.Option(None, help="Training steps (MLP default 2000 with the backbone trained, 10000 frozen)."),
    batch_size: int | None = typer.Option(None, help="Batch size (MLP default 32 with the backbone trained, 128 frozen)."),
    lr: float | None = typer.Option(None, help="Learning rate (MLP default 3e-4)."),
    normalization: str | None = typer.Option(None, help="mean_std (default), min_max or quantile."),
    checkpoint_every: int | None = typer.Option(None, help="Save resumable state every N steps (default 1000)."),
    seed: int | None = typer.Option(None, help="Seed of initialization, batches and the validation split."),
    name: str | None = typer.Option(None, help="Head name inside the folder (default ROBOT_INTERFACE)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the saved run of this head exactly."),
    rebuild_cache: bool = typer.Option(False, "--rebuild-cache", help="Recompute the feature cache."),
    train_vision_backbone: bool | None = typer.Option(
        None,
        "--train-vision-backbone/--frozen-vision-backbone",
        help="Train a copy of the vision backbone with the head on augmented images (the official recipe; no vision cache), "
        "or read the frozen backbone's cached features (faster). Default: head.yaml's vision_backbone.",
    ),
    no_universal_action: bool = typer.Option(
        False, "--no-universal-action", help="Ablation: feed the head zeros instead of u* (vision features only)."
    ),
    universal_action_dropout: float | None = typer.Option(
        None,
        metavar="P",
        help="Replace each training sample's u* by zeros with probability P, so the head cannot lean on it where vision says the same (default 0).",
    ),
    crop_area: tuple[float, float] | None = typer.Option(
        None,
        metavar="LOW HIGH",
        help="With a trained backbone or --feature-crops: fraction of each image's area its random crop keeps (default 0.8 1 trained, 0.5 1 feature crops).",
    ),
    crop_aspect: tuple[float, float] | None = typer.Option(
        None,
        metavar="LOW HIGH",
        help="With a trained backbone or --feature-crops: the crops' width/height ratio (default 0.75 1.333).",
    ),
    extractor_lora: int | None = typer.Option(
        None,
        "--extractor-lora",
        metavar="R",
        help="Train PEFT LoRA adapters of rank R on the extractor with the head (u* recomputed every step, no u* cache).",
    ),
    proprio_noise: float | None = typer.Option(
        None, metavar="STD", help="Std (rad or m) of Gaussian noise on proprio in training (heads with use_proprio; default 0.05)."
    ),
    feature_crops: int | None = typer.Option(
        None,
        metavar="K",
        help="Frozen backbone (implied): cache K random crops (--crop-area, --crop-aspect; colour jitter) of every frame besides the frame, and train on them (default 0).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Train a new head on the frozen extractor and codebook (u* cached), with its vision backbone trained or frozen."""
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.training.trainer import TrainConfig, train_head
    from uniact_adapt.workspace import load_workspace

    loaded = load_workspace(workspace)
    config = TrainConfig.defaults_for(
        loaded.head,
        steps=steps,
        batch_size=batch_size,
        lr=lr,
        normalization=normalization,
        checkpoint_every=checkpoint_every,
        seed=seed,
        train_vision_backbone=train_vision_backbone,
        universal_action=False if no_universal_action else None,
        universal_action_dropout=universal_action_dropout,
        extractor_lora_rank=extractor_lora,
        proprio_noise=proprio_noise,
        crop_area=crop_area,
        crop_aspect=crop_aspect,
        feature_crops=feature_crops,
    )
    model = load_extractor(extractor, checkpoint, processor)
    result = train_head(
        loaded,
        dataset,
        out or workspace / "heads",
        model,
        config,
        head_name=name,
        resume=resume,
        rebuild_cache=rebuild_cache,
        progress=not as_json,
    )
    if as_json:
        typer.echo(json.dumps(result.to_json()))
    else:
        typer.echo(
            f"trained head {result.head_name!r} in {result.head_folder} ({result.steps} steps, "
            f"{result.train_seconds:.1f} s; features {'from cache' if result.cache_hit else f'cached in {result.cache_seconds:.1f} s'})"
        )


@app.command("eval")
def eval_command(
    workspace: Path = typer.Argument(..., help="Robot workspace folder."),
    head: Path = typer.Option(..., help="Head checkpoint folder (or one head's .json file)."),
    head_name: str | None = typer.Option(None, help="Which head of the folder (default ROBOT_INTERFACE)."),
    episodes: int | None = typer.Option(None, min=1, help="Episodes (default: task.yaml, 50)."),
    variant: str | None = typer.Option(None, help="Task variant, e.g. easy or hard (default: task.yaml)."),
    seed: int | None = typer.Option(None, min=0, help="Seed of the first episode (default: task.yaml)."),
    video: int = typer.Option(0, "--video", min=0, help="Write MP4s of the first K episodes."),
    execution: str | None = typer.Option(
        None, help="replan, open_loop or ensemble (default: head.yaml's execution; unset: ensemble for ACT, replan for MLP)."
    ),
    open_loop_steps: int | None = typer.Option(None, min=1, help="Actions executed per chunk with --execution open_loop."),
    ensemble_decay: float | None = typer.Option(None, help="Temporal ensembling's weight decay (default: head.yaml's, 0.01)."),
    extractor: str | None = typer.Option(None, help="Extractor (default: the one the head was trained on)."),
    checkpoint: Path | None = typer.Option(None, help="basemodel.pt for uniact-0.5b, or a `pretrain` run folder for uniact-mini."),
    processor: Path | None = typer.Option(None, help="LLaVA-OneVision processor folder for uniact-0.5b."),
    out: Path | None = typer.Option(None, help="Folder for results and videos (default: the head folder)."),
    workers: int = typer.Option(1, min=1, help="Episodes run in parallel processes (same results as one)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Closed-loop rollouts of the workspace's task in PyBullet; success rate with a 95% interval."""
    from uniact_adapt.evaluation import evaluate
    from uniact_adapt.policy import Policy

    policy = Policy.load(
        workspace,
        head,
        head_name=head_name,
        extractor=extractor,
        checkpoint=checkpoint,
        processor=processor,
        execution=execution,
        open_loop_steps=open_loop_steps,
        ensemble_decay=ensemble_decay,
    )
    folder = out or (head if head.is_dir() else head.parent)
    report = evaluate(
        policy, episodes=episodes, variant=variant, seed=seed, videos=video, out=folder, progress=not as_json, workers=workers
    )
    if as_json:
        typer.echo(
            json.dumps(
                {
                    key: report.summary()[key]
                    for key in ("success_rate", "ci95", "episodes", "latency_ms", "refused_steps", "results_file", "videos")
                }
            )
        )
        return
    low, high = report.ci95
    typer.echo(
        f"{report.task} ({report.variant}): success {report.success_rate:.0%} over {report.episodes} episodes "
        f"(95% CI {low:.0%}-{high:.0%}), policy latency {report.latency_ms:.1f} ms/step"
    )
    if report.refused_steps:
        typer.echo(
            f"warning: {report.refused_steps} non-finite actions were refused (the last safe command held); see refused_steps per episode"
        )
    typer.echo(f"per-episode results: {report.results_file}")
    for path in report.videos:
        typer.echo(f"video: {path}")
