"""What DART demonstrations and more of them buy: `collect --dart-noise METRES` and the demo count, same head recipe.

    python -m benchmarks.dart --json            # the defaults, 1 cm and 100/200/400 demos: benchmarks/results/dart.json
    python -m benchmarks.dart --noise 0 0.01 0.02 --demos 100 --results /tmp/dart-levels.json --json   # noise levels
    python -m benchmarks.dart --noise 0 0.01 --demos 2 4 --eval-episodes 1 --steps 20 \\
        --work /tmp/dart-quick --results /tmp/dart-quick.json                    # a quick check

The README main job's setting: AIRBOT `stack_cube` easy, `abs_joint`, the workspace's default head
(`new-robot airbot`) on the frozen embedded uniact-mini, demos from seed 0 and evaluation from
task.yaml's seed (100000). Per noise level: the expert's success in collection (noisy attempts
can fail; only successes are kept), the head's success and its 95% interval. Per noise level the
demo counts share one sequence of seeds: a larger count's collection starts from a copy of the
next smaller one and adds the seeds after it. Every stage is reused by a rerun with the same
settings (a collection resumes, a finished head or evaluation is kept).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VARIANT = "easy"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.01], help="DART noise levels (m at the TCP)")
    parser.add_argument("--demos", type=int, nargs="+", default=[100, 200, 400], help="demo counts, each trained and evaluated")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--steps", type=int, default=10_000, help="head training steps")
    parser.add_argument("--workers", type=int, default=2, help="collection and evaluation processes")
    parser.add_argument("--extractor", default=None, help="default: the shipped uniact-mini")
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-dart")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "dart.json")
    parser.add_argument("--json", action="store_true", help="write --results")
    args = parser.parse_args()

    from benchmarks.benchmark_setup import default_extractor_name, repo_relative, reuse_or_run, workspace_at
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.evaluation import evaluate
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.policy import Policy
    from uniact_adapt.training.trainer import TrainConfig, train_head

    extractor_name = default_extractor_name(args.extractor)
    extractor = load_extractor(extractor_name)
    workspace = workspace_at(args.work / "airbot", "airbot", interface="abs_joint")
    rows = []
    for noise in args.noise:
        for count in sorted(args.demos):
            folder = args.work / f"noise_{noise:g}" / f"{count}_demos"
            demos, heads = folder / "demos", folder / "heads"
            smaller = _largest_smaller_collection(folder.parent, count)
            if not demos.exists() and smaller is not None:
                shutil.copytree(smaller, demos)  # the same seeds, then the ones after them
            settings = {"noise": noise, "demos": count, "variant": VARIANT, "extractor": extractor_name}
            collected = reuse_or_run(
                folder / "benchmark-collect.json",
                settings,
                lambda: collect(
                    workspace,
                    demos,
                    CollectConfig(episodes=count, variant=VARIANT, workers=args.workers, cameras=workspace.head.cameras, dart_noise=noise),
                    resume=demos.exists(),
                ).to_json(),
            )
            settings["steps"] = args.steps
            trained = reuse_or_run(
                folder / "benchmark-train.json",
                settings,
                lambda: train_head(workspace, demos, heads, extractor, TrainConfig(steps=args.steps), resume=heads.exists()).to_json(),
                folder=heads,
            )
            settings["eval_episodes"] = args.eval_episodes
            report = reuse_or_run(
                folder / "benchmark-eval.json",
                settings,
                lambda: evaluate(
                    Policy.load(workspace, heads),
                    episodes=args.eval_episodes,
                    variant=VARIANT,
                    seed=workspace.task.seed,
                    out=heads,
                    workers=args.workers,
                ).summary(),
            )
            row = {
                "dart_noise": noise,
                "demos": count,
                "expert_success_in_collect": collected["success_rate"],
                "attempts": collected["attempts"],
                "seconds_to_add_demos": collected["seconds"],
                "success_rate": report["success_rate"],
                "ci95": report["ci95"],
                "episodes": report["episodes"],
                "train_seconds": trained.get("train_seconds"),
                "results_file": report["results_file"],
            }
            rows.append(row)
            print(json.dumps(repo_relative(row, ROOT)), flush=True)
    if args.json:
        result = {
            "command": " ".join(["python -m benchmarks.dart", *sys.argv[1:]]),
            "robot": "airbot",
            "interface": "abs_joint",
            "task": "stack_cube",
            "variant": VARIANT,
            "extractor": extractor_name,
            "demo_seeds_from": 0,
            "eval_seed_from": workspace.task.seed,
            "training_seed": 0,
            "steps": args.steps,
            "rows": rows,
        }
        write_text_atomic(args.results, json.dumps(repo_relative(result, ROOT), indent=2) + "\n")


def _largest_smaller_collection(noise_folder: Path, count: int) -> Path | None:
    """The finished collection of this noise level with the most demos below `count`, if any."""
    finished = [
        (int(path.parent.name.split("_")[0]), path.parent / "demos") for path in noise_folder.glob("*_demos/benchmark-collect.json")
    ]
    smaller = [(n, demos) for n, demos in finished if n < count]
    return max(smaller)[1] if smaller else None


if __name__ == "__main__":
    main()
