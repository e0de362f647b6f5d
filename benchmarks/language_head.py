"""Does the frozen uniact-mini carry the instruction? A closed-loop head on it, on the language test's task.

    python -m benchmarks.language_head --json      # writes benchmarks/results/language_head.json
    python -m benchmarks.language_head --demos 300 600 --steps 10000 --eval-episodes 50   # the defaults
    python -m benchmarks.language_head --demos 2 --steps 20 --eval-episodes 1 \\
        --work /tmp/language-head-quick --results /tmp/language-head-quick.json     # a quick check

The language test of `benchmarks/transfer.py` runs a pretraining head: `lift` easy on the Panda
under `abs_joint` (the `panda_abs_joint` domain), two cubes, only the instruction names the one
to lift. This benchmark trains a new head for that task instead, as `uniact-adapt train` trains
one for a new robot: the workspace's default closed-loop MLP recipe on cached features of the
frozen extractor (hard u* and the primary view's backbone tokens, the one view the pretraining
heads read), on N scripted demos collected with the pretraining data's seeds (`lift_more`, from
80000) and domain randomization. Only u* depends on the instruction, so a head that lifts the
named cube and leaves the other down far above chance (50%) reads the instruction from u*.

It asks what a pretraining head lacks: during pretraining the head learns from soft codes of
augmented crops and sees each of its frames about once, here it learns from hard codes of plain
images for many epochs (what the recipe's `head_refinement` phase gives the pretraining heads).
Scoring, seeds and episodes are those of the language test. Finished heads and evaluations are
reused when rerun; a larger demo count resumes the collection of a smaller one.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROBOT, INTERFACE, TASK, VARIANT = "panda", "abs_joint", "lift", "easy"
CAMERAS = ["primary"]
DEMO_SEED = 80000  # the pretraining recipe's `lift_more` seeds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-language-head")
    parser.add_argument("--demos", type=int, nargs="+", default=[300, 600])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, help="first evaluation seed (default: task.yaml's, 100000, the language test's)")
    parser.add_argument("--checkpoint", type=Path, help="a pretraining run of your own (default: the shipped uniact-mini)")
    parser.add_argument("--workers", type=int, default=2, help="collection processes")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "language_head.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    from benchmarks.benchmark_setup import instruction_result, repo_relative, reuse_or_run, workspace_for_task
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.config import dump_model, write_text_atomic
    from uniact_adapt.evaluation import evaluate
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.policy import Policy
    from uniact_adapt.sim.scene import SceneConfig
    from uniact_adapt.training.trainer import TrainConfig, train_head
    from uniact_adapt.workspace import HEAD_FILE, load_workspace

    quiet = args.json
    folder = args.work / f"{ROBOT}_{INTERFACE}"
    workspace = workspace_for_task(folder, ROBOT, interface=INTERFACE, task=TASK, variant=VARIANT, episodes=args.eval_episodes)
    if workspace.head.backbone_cameras != CAMERAS:
        head = workspace.head.model_copy(update={"backbone_cameras": CAMERAS})
        write_text_atomic(folder / HEAD_FILE, dump_model(head, "Head config: the primary view only, as the pretraining heads read."))
        workspace = load_workspace(folder)
    eval_seed = workspace.task.seed if args.eval_seed is None else args.eval_seed

    extractor = load_extractor("uniact-mini", checkpoint=args.checkpoint)
    weights_sha = extractor.identity().weights_sha256
    checkpoint_flag = f" --checkpoint {args.checkpoint}" if args.checkpoint else ""
    rows, previous = {}, None
    for count in sorted(args.demos):
        demos = args.work / f"demos_{count}"
        if not demos.exists() and previous is not None:
            shutil.copytree(previous, demos)  # the same seeds: resume from the smaller collection
        collect(
            workspace,
            demos,
            CollectConfig(
                episodes=count,
                task=TASK,
                variant=VARIANT,
                seed=DEMO_SEED,
                workers=args.workers,
                cameras=CAMERAS,
                scene=SceneConfig.randomized(),
            ),
            resume=demos.exists(),
            progress=not quiet,
        )
        previous = demos
        heads = args.work / "heads" / f"demos_{count}"
        config = TrainConfig(steps=args.steps)
        settings = {"demos": count, "extractor_sha256": weights_sha, "train": config.model_dump(mode="json")}
        trained = reuse_or_run(
            heads / "benchmark-train.json",
            settings,
            lambda: train_head(workspace, demos, heads, extractor, config, resume=heads.exists(), progress=not quiet).to_json(),
            folder=heads,
        )
        report = reuse_or_run(
            heads / "benchmark-eval.json",
            {**settings, "eval_episodes": args.eval_episodes, "eval_seed": eval_seed},
            lambda: evaluate(
                Policy.load(workspace, heads, checkpoint=args.checkpoint),
                episodes=args.eval_episodes,
                variant=VARIANT,
                seed=eval_seed,
                out=heads,
                progress=not quiet,
            ).summary(),
        )
        rows[str(count)] = {
            **instruction_result(report),
            "train_seconds": trained["train_seconds"],
            "validation_loss": trained["validation_loss"],
            "commands": [
                f"uniact-adapt collect {folder} --episodes {count} --task {TASK} --variant {VARIANT} --seed {DEMO_SEED} "
                f"--cameras {','.join(CAMERAS)} --randomize --out {demos}",
                f"uniact-adapt train {folder} --dataset {demos} --extractor uniact-mini{checkpoint_flag} --steps {config.steps} "
                f"--seed 0 --out {heads}",
                f"uniact-adapt eval {folder} --head {heads}{checkpoint_flag} --episodes {args.eval_episodes} --variant {VARIANT} "
                f"--seed {eval_seed}",
            ],
        }

    result = {
        "task": f"{TASK}/{VARIANT} on {ROBOT} {INTERFACE} (two cubes; only the instruction names the one to lift)",
        "extractor": {
            "name": "uniact-mini",
            "checkpoint": str(args.checkpoint) if args.checkpoint else "shipped",
            "weights_sha256": weights_sha,
        },
        "head": "the workspace's default closed-loop MLP (512-512, proprio, 16-step chunks, ensembled), primary view",
        "steps": args.steps,
        "chance": 0.5,
        "by_demos": repo_relative(rows, ROOT),
    }
    write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    if args.json:
        print(json.dumps(result))
    else:
        for count, row in rows.items():
            print(
                f"{count} demos: follows the instruction in {row['follows_instruction']:.0%} (CI {row['ci95'][0]:.0%}-{row['ci95'][1]:.0%}), "
                f"nearer the named cube in {row['named_cube_nearer']:.0%}"
            )


if __name__ == "__main__":
    main()
