"""The README's main job: adapt UniAct to the AIRBOT Play end to end on the embedded extractor.

    new-robot airbot (abs_joint) → collect 200 scripted demos → train the MLP head and its vision
    backbone (head.yaml's default) on the frozen extractor and codebook (u* cached) → eval 50
    closed-loop episodes (easy) → success rate + video

Every step is resumable: rerunning continues the collection and the training where they stopped.
Heads are kept per extractor (`heads/<extractor>`), so a rerun with another extractor trains anew.
Without the embedded weights (a checkout that lacks them) the job runs on the untrained stand-in
`uniact-mini-random` and says so in its output.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from uniact_adapt.collect import CollectConfig, collect
from uniact_adapt.evaluation import evaluate
from uniact_adapt.extractors.registry import EMBEDDED_WEIGHTS, load_extractor
from uniact_adapt.policy import Policy
from uniact_adapt.scaffold import new_robot
from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt.workspace import ROBOT_FILE, load_workspace


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    # 200 demos: the best measured trade of success for time (benchmarks/dart.py; docs/results.md).
    parser.add_argument("--episodes", type=int, default=200, help="demonstrations to collect")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--steps", type=int, default=None, help="head training steps (default: the workspace recipe's)")
    parser.add_argument("--workers", type=int, default=2, help="processes for collection and evaluation")
    parser.add_argument(
        "--extractor", default=None, help="default: uniact-mini (embedded), or its untrained stand-in when the weights are missing"
    )
    args = parser.parse_args()

    started = time.monotonic()
    extractor_name = args.extractor or ("uniact-mini" if EMBEDDED_WEIGHTS.is_file() else "uniact-mini-random")
    if extractor_name == "uniact-mini-random":
        print("note: the embedded uniact-mini weights are missing; using the untrained stand-in uniact-mini-random")
    folder = args.out / "airbot"
    if not (folder / ROBOT_FILE).is_file():
        new_robot("airbot", interface="abs_joint", out=folder)
    workspace = load_workspace(folder)
    print(f"[1/4] workspace {folder}: {workspace.robot.name}, {workspace.robot.interface}, task {workspace.task.task}")

    demos = folder / "demos"
    report = collect(
        workspace, demos, CollectConfig(episodes=args.episodes, workers=args.workers, cameras=workspace.head.cameras), resume=demos.exists()
    )
    print(f"[2/4] {report.episodes} demos in {demos} (expert success {report.success_rate:.0%}, {report.seconds:.0f} s)")

    heads = folder / "heads" / extractor_name
    extractor = load_extractor(extractor_name)
    trained = train_head(
        workspace, demos, heads, extractor, TrainConfig.defaults_for(workspace.head, steps=args.steps), resume=heads.exists()
    )
    print(
        f"[3/4] head {trained.head_name} trained in {trained.train_seconds:.0f} s "
        f"(features {'from cache' if trained.cache_hit else f'cached in {trained.cache_seconds:.0f} s'})"
    )

    policy = Policy.load(workspace, heads)
    result = evaluate(policy, episodes=args.eval_episodes, variant="easy", videos=1, out=folder / "eval", workers=args.workers)
    low, high = result.ci95
    print(
        f"[4/4] stack_cube easy: success {result.success_rate:.0%} over {result.episodes} episodes "
        f"(95% CI {low:.0%}-{high:.0%}), policy latency {result.latency_ms:.1f} ms/step"
    )
    print(f"video: {result.videos[0] if result.videos else 'none'}; per-episode results: {result.results_file}")
    print(json.dumps({"extractor": extractor_name, **result.summary(), "minutes": round((time.monotonic() - started) / 60, 1)}))


if __name__ == "__main__":
    main()
