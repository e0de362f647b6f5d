"""AIRBOT fast adaptation, the paper's experiment: `stack_cube`, the default recipe's demos (200, with
the DART noise `new-robot` writes into task.yaml), 50 eval episodes each, for every control
interface, `easy` and `hard`: the MLP head `new-robot` writes with the training recipe it gets by
default (head.yaml's `vision_backbone: trained`: the vision backbone trains with the head, rows
`<interface>/<variant>`), the same head on the frozen backbone's cached features
(`train --frozen-vision-backbone`, rows `frozen/<interface>/<variant>`), and LeRobot's ACTPolicy
trained from scratch on the same demos for the same wall-clock budget as our default adaptation run
(u* caching + head training).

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
RECIPES = ("default", "frozen")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-adaptation")
    parser.add_argument("--demos", type=int, default=200, help="demos per variant (default: what `make demo` collects)")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--steps", type=int, default=None, help="training steps of every head (default: each recipe's)")
    parser.add_argument("--workers", type=int, default=2, help="collection and evaluation processes")
    parser.add_argument("--extractor", default=None, help="default: uniact-mini if shipped, else uniact-mini-random")
    parser.add_argument("--skip-lerobot", action="store_true", help="leave out the LeRobot ACT baseline")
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
    quiet = args.json

    def recipe_config(head, recipe: str) -> TrainConfig:
        """`default`: what `train` does with head.yaml as `new-robot` wrote it; `frozen`: with --frozen-vision-backbone."""
        return TrainConfig.defaults_for(head, steps=args.steps, train_vision_backbone=None if recipe == "default" else False)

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
        for interface, recipe in [(i, r) for r in RECIPES for i in INTERFACES]:
            workspace = workspace_for(interface, variant)
            dataset = demos if interface == "abs_joint" else args.work / f"demos_{variant}_{interface}"
            if not dataset.exists():
                relabel(demos, interface, dataset, progress=not quiet)
            row = f"{interface}/{variant}" if recipe == "default" else f"frozen/{interface}/{variant}"
            heads = workspace.root / ("heads-default" if recipe == "default" else "heads")
            config = recipe_config(workspace.head, recipe)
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
            options = " --frozen-vision-backbone" if recipe == "frozen" else ""
            options += f" --steps {args.steps}" if args.steps else ""
            commands.append(f"uniact-adapt train {workspace.root} --dataset {dataset} --extractor {extractor_name}{options} --out {heads}")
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
            "train": {recipe: recipe_config(workspace_for("abs_joint", "easy").head, recipe).recipe() for recipe in RECIPES},
            "seeds": {"demos": "0..", "eval": "100000.."},
            "commands": commands,
        },
        ROOT,
    )
    write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
