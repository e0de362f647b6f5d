"""AIRBOT fast adaptation, the paper's experiment: `stack_cube`, 100 demos, 50 eval episodes each,
an MLP head on the frozen extractor for every control interface, `easy` and `hard`; plus
LeRobot's ACTPolicy trained from scratch on the same demos for the same wall-clock budget as our
whole adaptation run (feature caching + head training).

    python benchmarks/adaptation.py --json                 # writes benchmarks/results/adaptation.json
    python benchmarks/adaptation.py --demos 4 --eval-episodes 1 --steps 50 --work /tmp/quick --results /tmp/quick.json  # a quick check

Demos are collected once per variant (abs_joint) and relabelled into the other interfaces, so
every interface learns from the same trajectories. Everything resumes when rerun.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

INTERFACES = ("abs_joint", "rel_joint", "abs_eef", "rel_eef")
VARIANTS = ("easy", "hard")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-adaptation")
    parser.add_argument("--demos", type=int, default=100)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--extractor", default=None, help="default: uniact-mini if shipped, else uniact-mini-random")
    parser.add_argument("--skip-lerobot", action="store_true", help="leave out the LeRobot ACT baseline")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "adaptation.json",
                        help="where to write the JSON (point quick checks elsewhere)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    from benchmark_setup import default_extractor_name, workspace_at
    from lerobot_act_baseline import ACTAdapter, train_act

    from uniact_adapt.data.relabel import relabel
    from uniact_adapt.evaluation import evaluate
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.policy import Policy
    from uniact_adapt.sim.collect import CollectConfig, collect
    from uniact_adapt.training.trainer import TrainConfig, train_head

    extractor_name = default_extractor_name(args.extractor)
    extractor = load_extractor(extractor_name)
    quiet = args.json

    def workspace_for(interface: str, variant: str):
        return workspace_at(args.work / f"airbot_{interface}_{variant}", "airbot", interface=interface)

    success, budgets, commands = {}, {}, []
    for variant in VARIANTS:
        base = workspace_for("abs_joint", variant)
        demos = args.work / f"demos_{variant}"
        collect(base, demos, CollectConfig(episodes=args.demos, variant=variant, workers=2, cameras=base.head.cameras),
                resume=demos.exists(), progress=not quiet)
        commands.append(f"uniact-adapt collect {base.root} --episodes {args.demos} --variant {variant} --workers 2 "
                        f"--cameras {','.join(base.head.cameras)} --out {demos}")
        for interface in INTERFACES:
            workspace = workspace_for(interface, variant)
            dataset = demos if interface == "abs_joint" else args.work / f"demos_{variant}_{interface}"
            if not dataset.exists():
                relabel(demos, interface, dataset, progress=not quiet)
            heads = workspace.root / "heads"
            trained = train_head(workspace, dataset, heads, extractor, TrainConfig(steps=args.steps), resume=heads.exists(), progress=not quiet)
            # Our adaptation run's wall time: feature caching + head training (a fresh run; a rerun
            # that finds the head finished measures only what it redid).
            budgets[f"{interface}/{variant}"] = trained.cache_seconds + trained.train_seconds
            report = evaluate(Policy.load(workspace, heads), episodes=args.eval_episodes, variant=variant, out=heads, progress=not quiet)
            success[f"{interface}/{variant}"] = report.success_rate
            commands.append(f"uniact-adapt train {workspace.root} --dataset {dataset} --extractor {extractor_name} --steps {args.steps}")
            commands.append(f"uniact-adapt eval {workspace.root} --head {heads} --episodes {args.eval_episodes} --variant {variant}")

    if not args.skip_lerobot:
        workspace = workspace_for("abs_joint", "easy")
        budget = budgets["abs_joint/easy"]
        policy, pre, post, steps = train_act(args.work / "demos_easy", budget)
        report = evaluate(ACTAdapter(workspace, policy, pre, post), episodes=args.eval_episodes, variant="easy",
                          out=args.work / "lerobot_act", progress=not quiet)
        success["lerobot_act/abs_joint/easy"] = report.success_rate
        budgets["lerobot_act/abs_joint/easy"] = budget
        commands.append(f"lerobot ACTPolicy (defaults, pretrained_backbone_weights=None), {steps} steps in {budget:.0f} s wall clock")

    result = {
        "success": success,
        "budget_seconds": {k: round(v, 1) for k, v in budgets.items()},
        "extractor": extractor_name,
        "demos": args.demos, "eval_episodes": args.eval_episodes, "steps": args.steps,
        "seeds": {"demos": "0..", "eval": "100000.."},
        "commands": commands,
    }
    args.results.parent.mkdir(parents=True, exist_ok=True)
    args.results.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
