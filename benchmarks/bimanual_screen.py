"""Screens of the bimanual ACT head: one head.yaml or training change at a time, on the demos of
`benchmarks/bimanual.py`, evaluated with one or more execution modes.

    python -m benchmarks.bimanual_screen --task cup_on_plate --label no-proprio --set use_proprio=false \
        --executions ensemble open_loop --episodes 20

    python -m benchmarks.bimanual_screen --task transport_pen --label base --executions ensemble:0.3 open_loop:8

Copies the bimanual benchmark's workspace for the task (`BENCH/airbot_bimanual_TASK`, made by
`python -m benchmarks.bimanual --parts bimanual`; `--task cup_on_plate:thick` reads
`..._cup_on_plate_thick`) to `WORK/TASK-LABEL`, applies each `--set FIELD=VALUE` to its head.yaml
(dotted for nested fields: `act.dropout=0.1`; values are YAML) and each `--train-set FIELD=VALUE`
to the training options (`proprio_noise=0.2`), trains on the same demos with the ACT defaults (seed
0) and evaluates each execution on the task's evaluation seeds (`ensemble:DECAY` sets the
ensembling decay, `open_loop:STEPS` the actions run per chunk; whole chunks without). With neither
option it evaluates the benchmark's own head. Every run is reused by a rerun with the same
settings; results are merged into `--results` (default `benchmarks/results/bimanual_screen.json`)
under `TASK/LABEL/success/EXECUTION`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

import yaml

from benchmarks.bimanual import BIMANUAL_TASKS, run_name  # the benchmark whose heads this screens

ROOT = Path(__file__).resolve().parents[1]


def assignments(pairs: list[str], option: str) -> dict:
    """`FIELD=VALUE` pairs as a nested dict (dotted fields nest), values parsed as YAML."""
    nested: dict = {}
    for pair in pairs:
        field, sep, value = pair.partition("=")
        if not sep or not field:
            raise SystemExit(f"error: {option} {pair!r}: expected FIELD=VALUE")
        *parents, leaf = field.split(".")
        target = nested
        for parent in parents:
            target = target.setdefault(parent, {})
        target[leaf] = yaml.safe_load(value)
    return nested


def execution_of(spec: str) -> tuple[str, str, float | None]:
    """`ensemble`, `ensemble:DECAY`, `open_loop`, `open_loop:STEPS` or `replan` as (name, mode, value)."""
    mode, sep, value = spec.partition(":")
    if mode not in ("ensemble", "open_loop", "replan") or (sep and mode == "replan"):
        raise SystemExit(f"error: --executions {spec!r}: expected ensemble[:DECAY], open_loop[:STEPS] or replan")
    try:
        number = None if not sep else (int(value) if mode == "open_loop" else float(value))
    except ValueError:
        raise SystemExit(f"error: --executions {spec!r}: {value!r} is not a number") from None
    return spec.replace(":", "-"), mode, number


def merged(base: dict, changes: dict) -> dict:
    return {**base, **{k: merged(base.get(k, {}), v) if isinstance(v, dict) else v for k, v in changes.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True, choices=BIMANUAL_TASKS)
    parser.add_argument("--label", required=True, help="name of this screen's run")
    parser.add_argument("--set", dest="head_set", nargs="*", default=[], metavar="FIELD=VALUE", help="head.yaml changes")
    parser.add_argument("--train-set", nargs="*", default=[], metavar="FIELD=VALUE", help="training option changes")
    parser.add_argument(
        "--executions",
        nargs="+",
        default=["ensemble"],
        metavar="MODE[:VALUE]",
        help="ensemble[:DECAY], open_loop[:STEPS] (default: whole chunks) or replan",
    )
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--bench", type=Path, default=ROOT / "runs" / "bench-bimanual", help="benchmarks/bimanual.py's --work")
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bimanual-screen")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "bimanual_screen.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    from benchmarks.benchmark_setup import default_extractor_name, repo_relative, reuse_or_run
    from uniact_adapt.config import dump_model, parse_model, write_text_atomic
    from uniact_adapt.errors import UniactError
    from uniact_adapt.evaluation import evaluate
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.heads.config import HeadConfig
    from uniact_adapt.policy import Policy
    from uniact_adapt.training.trainer import TrainConfig, train_head
    from uniact_adapt.workspace import HEAD_FILE, load_workspace

    base = args.bench / f"airbot_bimanual_{run_name(args.task)}"
    demos = args.bench / f"demos_{run_name(args.task)}"
    if not (base / HEAD_FILE).is_file() or not demos.is_dir():
        raise SystemExit(
            f"error: no bimanual benchmark workspace and demos in {args.bench}; "
            f"run `python -m benchmarks.bimanual --parts bimanual --tasks {args.task}` first"
        )
    changed = bool(args.head_set or args.train_set)
    # No change: evaluate the benchmark's own head, trained by bimanual.py.
    folder = args.work / f"{run_name(args.task)}-{args.label}" if changed else base
    try:
        executions = [execution_of(spec) for spec in args.executions]
        base_workspace = load_workspace(base)
        head = parse_model(
            HeadConfig, merged(base_workspace.head.model_dump(mode="json"), assignments(args.head_set, "--set")), f"--set of {args.label}"
        )
        if not folder.is_dir():
            staging = folder.with_name(f".{folder.name}.tmp")
            shutil.rmtree(staging, ignore_errors=True)
            shutil.copytree(base, staging, ignore=shutil.ignore_patterns("heads"))
            write_text_atomic(
                staging / HEAD_FILE, dump_model(head, f"Screen {args.label}: head.yaml of {base} with {' '.join(args.head_set)}.")
            )
            staging.rename(folder)
        workspace = load_workspace(folder)
        if workspace.head.trained_fields() != head.trained_fields():
            raise UniactError(f"{folder}/{HEAD_FILE} differs from the --set asked for; remove {folder} or choose another --label")
        config = TrainConfig.defaults_for(head, **assignments(args.train_set, "--train-set"))
    except UniactError as error:
        raise SystemExit(f"error: {error}") from None

    extractor_name = default_extractor_name(None)
    heads = folder / "heads"
    head_name = f"{workspace.robot.name}_{workspace.robot.interface}"
    # A finished training (by bimanual.py or `uniact-adapt train`) returns its own record, with its times.
    trained = train_head(
        workspace, demos, heads, load_extractor(extractor_name), config, head_name=head_name, resume=heads.exists(), progress=not args.json
    ).to_json()
    evaluations = {}
    for name, execution, value in executions:

        def run_eval() -> dict:
            option = {"open_loop": "open_loop_steps", "ensemble": "ensemble_decay"}.get(execution)
            policy = Policy.load(workspace, heads, head_name=head_name, execution=execution, **({option: value} if option else {}))
            report = evaluate(policy, episodes=args.episodes, out=heads / f"screen-{name}", progress=not args.json)
            return {**report.summary(), **policy.execution_settings}

        settings = {
            "demos": str(demos),
            "head": head.trained_fields(),
            "train": config.model_dump(mode="json"),
            "execution": name,
            "episodes": args.episodes,
        }
        evaluations[name] = reuse_or_run(heads / f"screen-eval-{name}.json", settings, run_eval)
    entry = {
        "set": args.head_set,
        "train_set": args.train_set,
        "validation_loss": trained["validation_loss"],
        "train_seconds": trained["train_seconds"],
        "success": {e: {k: r[k] for k in ("success_rate", "ci95", "episodes")} for e, r in evaluations.items()},
        "commands": ["python -m benchmarks.bimanual_screen " + " ".join(sys.argv[1:])],
    }
    entry = repo_relative(entry, ROOT)
    results = json.loads(args.results.read_text()) if args.results.is_file() else {}
    earlier = results.setdefault(args.task, {}).get(args.label, {})
    if (earlier.get("set"), earlier.get("train_set")) == (args.head_set, args.train_set):  # other executions of this run
        entry["success"] = {**earlier["success"], **entry["success"]}
        entry["commands"] = list(dict.fromkeys(earlier["commands"] + entry["commands"]))
    results[args.task][args.label] = entry
    write_text_atomic(args.results, json.dumps(results, indent=2) + "\n")
    print(json.dumps(entry) if args.json else json.dumps(entry, indent=2))


if __name__ == "__main__":
    main()
