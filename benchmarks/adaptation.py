"""AIRBOT fast adaptation, the paper's experiment: `stack_cube`, the default recipe's demos (200, with
the DART noise `new-robot` writes into task.yaml), 50 eval episodes each, an MLP head on the frozen
extractor for every control interface, `easy` and `hard`; the same head with its vision backbone
trained with it (`train --train-vision-backbone`, the official recipe) for the rows `--trained-backbone`
names, keyed `trained_backbone/<interface>/<variant>`; plus
LeRobot's ACTPolicy trained from scratch on the same demos for the same wall-clock budget as our
whole adaptation run (feature caching + head training).

    python -m benchmarks.adaptation --json                 # writes benchmarks/results/adaptation.json
    python -m benchmarks.adaptation --demos 4 --eval-episodes 1 --steps 50 --work /tmp/quick --results /tmp/quick.json  # a quick check

Demos are collected once per variant (abs_joint) and relabelled into the other interfaces, so
every interface learns from the same trajectories. Everything resumes when rerun: finished heads
and evaluations are reused. The feature cache lives in `<work>/feature-cache` (unless
`$UNIACT_ADAPT_CACHE` is set), so the first run pays for its own caching and the LeRobot budget
includes it.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

INTERFACES = ("abs_joint", "rel_joint", "abs_eef", "rel_eef")
VARIANTS = ("easy", "hard")
# The trained-backbone recipe, as benchmarks/transfer.py's `finetuned` rows: a backbone step costs
# about 14x a cached-feature step on 2 cores, so fewer, smaller batches.
TRAINED_BACKBONE = {"steps": 4000, "batch_size": 32, "train_vision_backbone": True, "crop_area": (0.8, 1.0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-adaptation")
    parser.add_argument("--demos", type=int, default=200, help="demos per variant (default: what `make demo` collects)")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=2, help="collection and evaluation processes")
    parser.add_argument("--extractor", default=None, help="default: uniact-mini if shipped, else uniact-mini-random")
    parser.add_argument("--skip-lerobot", action="store_true", help="leave out the LeRobot ACT baseline")
    parser.add_argument(
        "--trained-backbone",
        default="abs_joint/easy,abs_joint/hard",
        help="INTERFACE/VARIANT rows, comma-separated, also run with the vision backbone trained (empty: none)",
    )
    parser.add_argument(
        "--results",
        type=Path,
        default=ROOT / "benchmarks" / "results" / "adaptation.json",
        help="where to write the JSON (point quick checks elsewhere)",
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("UNIACT_ADAPT_CACHE", str(args.work / "feature-cache"))

    from benchmarks.benchmark_setup import default_extractor_name, repo_relative, reuse_or_run, workspace_at
    from benchmarks.lerobot_act_baseline import ACTAdapter, train_act
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.data.relabel import relabel
    from uniact_adapt.evaluation import evaluate
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.policy import Policy
    from uniact_adapt.training.trainer import TrainConfig, train_head

    extractor_name = default_extractor_name(args.extractor)
    extractor = load_extractor(extractor_name)
    trained_backbone_rows = set(_names(args.trained_backbone))
    unknown = sorted(trained_backbone_rows - {f"{i}/{v}" for i in INTERFACES for v in VARIANTS})
    if unknown:
        parser.error(f"--trained-backbone: no row {unknown[0]!r}; rows are INTERFACE/VARIANT of {INTERFACES} and {VARIANTS}")
    quiet = args.json

    def workspace_for(interface: str, variant: str):
        return workspace_at(args.work / f"airbot_{interface}_{variant}", "airbot", interface=interface)

    success, ci95, budgets, commands = {}, {}, {}, []
    for variant in VARIANTS:
        base = workspace_for("abs_joint", variant)
        demos = args.work / f"demos_{variant}"
        collect(
            base,
            demos,
            CollectConfig(episodes=args.demos, variant=variant, workers=args.workers, cameras=base.head.cameras),
            resume=demos.exists(),
            progress=not quiet,
        )
        commands.append(
            f"uniact-adapt collect {base.root} --episodes {args.demos} --variant {variant} --workers {args.workers} "
            f"--cameras {','.join(base.head.cameras)} --out {demos}"
        )
        for interface, recipe in [(i, "frozen") for i in INTERFACES] + [
            (i, "trained_backbone") for i in INTERFACES if f"{i}/{variant}" in trained_backbone_rows
        ]:
            workspace = workspace_for(interface, variant)
            dataset = demos if interface == "abs_joint" else args.work / f"demos_{variant}_{interface}"
            if not dataset.exists():
                relabel(demos, interface, dataset, progress=not quiet)
            row = f"{interface}/{variant}" if recipe == "frozen" else f"trained_backbone/{interface}/{variant}"
            heads = workspace.root / ("heads" if recipe == "frozen" else "heads-trained-backbone")
            config = TrainConfig(steps=args.steps) if recipe == "frozen" else TrainConfig(**TRAINED_BACKBONE)
            settings = {"demos": args.demos, "extractor": extractor_name, "train": config.model_dump(mode="json")}

            def train() -> dict:
                return train_head(workspace, dataset, heads, extractor, config, resume=heads.exists(), progress=not quiet).to_json()

            def run_eval() -> dict:
                return evaluate(
                    Policy.load(workspace, heads),
                    episodes=args.eval_episodes,
                    variant=variant,
                    out=heads,
                    progress=not quiet,
                    workers=args.workers,
                ).summary()

            trained = reuse_or_run(heads / "benchmark-train.json", settings, train, folder=heads)
            # Our adaptation run's wall time: feature caching + head training, as first measured.
            budgets[row] = trained["cache_seconds"] + trained["train_seconds"]
            report = reuse_or_run(heads / "benchmark-eval.json", {**settings, "eval_episodes": args.eval_episodes}, run_eval)
            success[row] = report["success_rate"]
            ci95[row] = report["ci95"]
            options = (
                f"--steps {args.steps}"
                if recipe == "frozen"
                else f"--steps {config.steps} --batch-size {config.batch_size} --train-vision-backbone "
                f"--crop-area {config.crop_area[0]} {config.crop_area[1]}"
            )
            commands.append(f"uniact-adapt train {workspace.root} --dataset {dataset} --extractor {extractor_name} {options} --out {heads}")
            commands.append(
                f"uniact-adapt eval {workspace.root} --head {heads} --episodes {args.eval_episodes} --variant {variant} --workers {args.workers}"
            )

    if not args.skip_lerobot:
        workspace = workspace_for("abs_joint", "easy")
        budget = budgets["abs_joint/easy"]

        def train_and_eval_act() -> dict:
            policy, pre, post, steps = train_act(args.work / "demos_easy", budget)
            report = evaluate(
                ACTAdapter(workspace, policy, pre, post),
                episodes=args.eval_episodes,
                variant="easy",
                out=args.work / "lerobot_act",
                progress=not quiet,
            )
            return {"success_rate": report.success_rate, "steps": steps}

        act = reuse_or_run(
            args.work / "lerobot_act" / "benchmark.json",
            {"budget_seconds": round(budget, 1), "eval_episodes": args.eval_episodes},
            train_and_eval_act,
        )
        success["lerobot_act/abs_joint/easy"] = act["success_rate"]
        budgets["lerobot_act/abs_joint/easy"] = budget
        commands.append(
            f"lerobot ACTPolicy (defaults, pretrained_backbone_weights=None), {act['steps']} steps in {budget:.0f} s wall clock"
        )

    result = repo_relative(
        {
            "success": success,
            "ci95": ci95,
            "budget_seconds": {k: round(v, 1) for k, v in budgets.items()},
            "extractor": extractor_name,
            "demos": args.demos,
            "dart_noise": workspace_for("abs_joint", "easy").task.dart_noise,
            "eval_episodes": args.eval_episodes,
            "steps": args.steps,
            "seeds": {"demos": "0..", "eval": "100000.."},
            "commands": commands,
        },
        ROOT,
    )
    write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))


def _names(text: str) -> list[str]:
    return [name.strip() for name in text.split(",") if name.strip()]


if __name__ == "__main__":
    main()
