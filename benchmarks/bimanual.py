"""Bimanual AIRBOT with the ACT head, end to end on the bimanual tasks; and ACT vs MLP on
single-arm AIRBOT `stack_cube` hard.

    python -m benchmarks.bimanual --json                   # writes benchmarks/results/bimanual.json
    python -m benchmarks.bimanual --demos 2 --eval-episodes 1 --steps 5 --work /tmp/bim-quick --results /tmp/bim-quick.json  # a quick check

For `transport_pen`, `cup_on_plate` and `cup_on_plate` `thick` (a thicker plate, whose grasp
tolerates the height errors the learned grasps make): `new-robot airbot_bimanual --interface
bimanual_abs_joint --head act --act-size cpu` (top camera to the extractor; top and both wrist
cameras to the vision backbone; 14-d proprio; 14-d actions; the ACT size that trains on a CPU,
recorded as `act_config`) → collect scripted demos with those three cameras (`RECIPES`: 100,
`cup_on_plate` 250) → train the ACT head on the frozen extractor (per-view vision tokens cached;
5000 steps, `cup_on_plate` 10000) → evaluate with head.yaml's execution (whole 16-step chunks open
loop, as `new-robot --head act` writes), writing 2 videos.
`act_step_ms` is those trainings' time per step (the head alone, on cached features);
`adaptation_seconds` is feature caching + head training, as in adaptation.py, for a training that
ran uninterrupted on a cache it built (null otherwise: a resumed run times only its own part).

ACT vs MLP: `new-robot airbot --interface abs_joint`, once with `--head act` and once with the
default MLP head, both trained on the same 100 `stack_cube` hard demos (recorded with every camera
either head reads).

`--parts bimanual` or `--parts comparison` runs one half, and `--tasks` some of the bimanual tasks:
two processes can share a `--work` folder, one half each, on a machine with a core for each. The
JSON is written by a run of everything, which reuses what the partial runs finished.

Everything resumes when rerun: demos continue after their last saved episode, an interrupted
training continues from its last checkpoint (its times then count only the resumed part), and a
finished training or evaluation is reused while its settings are unchanged.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Per bimanual task, task[:variant] (variant default easy), its demos and training steps (None: the
# head's default), within the 100-250 demos: `cup_on_plate` needs the most (docs/results.md,
# bimanual). `cup_on_plate:thick` is `cup_on_plate` with a plate whose grasp has the margin
# the learned grasps need (uniact_adapt/sim/tasks/cup_on_plate.py).
RECIPES = {"transport_pen": (100, None), "cup_on_plate": (250, 10_000), "cup_on_plate:thick": (100, None)}
BIMANUAL_TASKS = tuple(RECIPES)
BIMANUAL_VARIANT = "easy"
COMPARISON_DEMOS = 100
BIMANUAL_INTERFACE = "bimanual_abs_joint"
BIMANUAL_VIDEOS = 2
COMPARISON_TASK, COMPARISON_VARIANT = "stack_cube", "hard"
COMPARED_HEADS = ("act", "mlp")
PARTS = ("bimanual", "comparison")
RUN_KEYS = {
    "train": ("steps", "steps_run", "train_seconds", "cache_seconds", "cache_hit", "validation_loss"),
    "eval": ("success_rate", "ci95", "episodes", "execution", "latency_ms", "results_file", "videos"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-bimanual")
    parser.add_argument("--demos", type=int, default=None, help="demos of every run (default: RECIPES, the comparison 100)")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument(
        "--steps", type=int, default=None, help="training steps of every head (default: RECIPES, else the head's: ACT 5000, MLP 10000)"
    )
    parser.add_argument("--act-size", choices=("cpu", "paper"), default="cpu", help="new-robot --act-size of the ACT workspaces")
    parser.add_argument("--extractor", default=None, help="default: uniact-mini if shipped, else uniact-mini-random")
    parser.add_argument(
        "--results",
        type=Path,
        default=ROOT / "benchmarks" / "results" / "bimanual.json",
        help="where to write the JSON (point quick checks elsewhere)",
    )
    parser.add_argument("--tasks", nargs="+", choices=BIMANUAL_TASKS, default=list(BIMANUAL_TASKS), help="bimanual tasks to run")
    parser.add_argument("--workers", type=int, default=2, help="collection processes")
    parser.add_argument(
        "--parts",
        nargs="+",
        choices=PARTS,
        default=list(PARTS),
        help="run only these halves; the JSON needs both (a run of both reuses what a partial run finished)",
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    from benchmarks.benchmark_setup import default_extractor_name, repo_relative, reuse_or_run, workspace_for_task
    from uniact_adapt.collect import DEFAULT_SEED, CollectConfig, collect
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.errors import UniactError
    from uniact_adapt.evaluation import evaluate
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.heads.config import HeadConfig
    from uniact_adapt.policy import Policy
    from uniact_adapt.scaffold import ACT_SIZES
    from uniact_adapt.training.trainer import TrainConfig, train_head

    extractor_name = default_extractor_name(args.extractor)
    extractor = load_extractor(extractor_name)
    quiet = args.json
    commands: list[str] = []

    def workspace(name: str, robot: str, interface: str, head: str, task: str, variant: str):
        """A scaffolded workspace whose task.yaml runs this task and variant for --eval-episodes."""
        folder = args.work / name
        scaffolded = workspace_for_task(
            folder, robot, interface=interface, head=head, act_size=args.act_size, task=task, variant=variant, episodes=args.eval_episodes
        )
        # A workspace from an earlier run is reused as it is: it must hold the ACT size asked for.
        if head == "act" and scaffolded.head.act != ACT_SIZES[args.act_size]:
            raise UniactError(
                f"{folder}/head.yaml holds another act: size than --act-size {args.act_size}; remove {folder} or choose another --work"
            )
        commands.append(
            f"uniact-adapt new-robot {robot} --interface {interface} --head {head}"
            + (f" --act-size {args.act_size}" if head == "act" else "")
            + f" --out {folder}  # then task.yaml: task {task}, variant {variant}, episodes {args.eval_episodes}"
        )
        return scaffolded

    def collect_demos(workspace, cameras: list[str], out: Path, episodes: int) -> None:
        collect(
            workspace, out, CollectConfig(episodes=episodes, workers=args.workers, cameras=cameras), resume=out.exists(), progress=not quiet
        )
        commands.append(
            f"uniact-adapt collect {workspace.root} --episodes {episodes} --workers {args.workers} --cameras {','.join(cameras)} --out {out}"
        )

    def adapt(workspace, demos: Path, episodes: int, steps: int | None = None, videos: int = 0) -> dict:
        """Train the workspace's head on the demos, then evaluate it with head.yaml's execution (or its default)."""
        heads = workspace.root / "heads"
        head_name = f"{workspace.robot.name}_{workspace.robot.interface}"
        config = TrainConfig.defaults_for(workspace.head, steps=steps)
        # Execution is evaluation's: changing it (or its default) re-runs only the evaluation.
        execution = workspace.head.default_execution
        settings = {
            "demos": str(demos),
            "episodes": episodes,
            "extractor": extractor_name,
            "steps": config.steps,
            "head": workspace.head.trained_fields(),
        }

        def train() -> dict:
            # A finished training (by `uniact-adapt train` too) returns its own record, with its times.
            return train_head(
                workspace, demos, heads, extractor, config, head_name=head_name, resume=heads.exists(), progress=not quiet
            ).to_json()

        def run_eval() -> dict:
            policy = Policy.load(workspace, heads, head_name=head_name, execution=execution)
            report = evaluate(policy, episodes=args.eval_episodes, videos=videos, out=heads, progress=not quiet)
            return {**report.summary(), "execution": policy.execution}

        trained = reuse_or_run(heads / "benchmark-train.json", settings, train, folder=heads)
        evaluated = reuse_or_run(
            heads / "benchmark-eval.json",
            {**settings, "eval_episodes": args.eval_episodes, "videos": videos, "execution": execution},
            run_eval,
        )
        commands.append(f"uniact-adapt train {workspace.root} --dataset {demos} --extractor {extractor_name} --steps {config.steps}")
        commands.append(
            f"uniact-adapt eval {workspace.root} --head {heads} --episodes {args.eval_episodes} "
            f"--execution {evaluated['execution']}" + (f" --video {videos}" if videos else "")
        )
        return {**{k: trained[k] for k in RUN_KEYS["train"]}, **{k: evaluated[k] for k in RUN_KEYS["eval"]}}

    recipes = {task: (args.demos or demos, args.steps or steps) for task, (demos, steps) in RECIPES.items()}
    comparison_demos = args.demos or COMPARISON_DEMOS
    runs, chunk_lengths = {}, set()
    if "bimanual" in args.parts:
        for task in args.tasks:
            name, variant = task_and_variant(task)
            bimanual = workspace(f"airbot_bimanual_{run_name(task)}", "airbot_bimanual", BIMANUAL_INTERFACE, "act", name, variant)
            demos = args.work / f"demos_{run_name(task)}"
            episodes, steps = recipes[task]
            collect_demos(bimanual, bimanual.head.cameras, demos, episodes)
            runs[task] = adapt(bimanual, demos, episodes, steps, videos=BIMANUAL_VIDEOS)
            chunk_lengths.add(bimanual.head.chunk_length)

    comparison = f"{COMPARISON_TASK}_{COMPARISON_VARIANT}"
    if "comparison" in args.parts:
        compared = {
            head: workspace(f"airbot_{head}_{comparison}", "airbot", "abs_joint", head, COMPARISON_TASK, COMPARISON_VARIANT)
            for head in COMPARED_HEADS
        }
        demos = args.work / f"demos_{comparison}"
        collect_demos(compared["act"], list(dict.fromkeys(c for w in compared.values() for c in w.head.cameras)), demos, comparison_demos)
        for head, head_workspace in compared.items():
            runs[f"{head}/{comparison}"] = adapt(head_workspace, demos, comparison_demos, args.steps)
    if set(args.parts) != set(PARTS) or set(args.tasks) != set(BIMANUAL_TASKS):
        tasks = args.tasks if "bimanual" in args.parts else []
        print(json.dumps(repo_relative({"parts": args.parts, "tasks": tasks, "runs": runs}, ROOT), indent=2))
        return

    bimanual_runs = [runs[task] for task in BIMANUAL_TASKS]
    steps_run = sum(run["steps_run"] for run in bimanual_runs)
    result = {
        "tasks": {task: runs[task]["success_rate"] for task in BIMANUAL_TASKS},
        "act_step_ms": round(1000 * sum(run["train_seconds"] for run in bimanual_runs) / steps_run, 2) if steps_run else None,
        # One uninterrupted run's caching + training; None where the cache already existed or the training resumed.
        "adaptation_seconds": {
            task: round(runs[task]["cache_seconds"] + runs[task]["train_seconds"], 1)
            if runs[task]["steps_run"] == runs[task]["steps"] and not runs[task]["cache_hit"]
            else None
            for task in BIMANUAL_TASKS
        },
        f"act_vs_mlp_{comparison}": {head: runs[f"{head}/{comparison}"]["success_rate"] for head in COMPARED_HEADS},
        "act_config": {
            "act_size": args.act_size,
            **ACT_SIZES[args.act_size].model_dump(mode="json"),
            "chunk_length": sorted(chunk_lengths),
            **TrainConfig.defaults_for(HeadConfig(type="act")).model_dump(mode="json", include={"batch_size", "lr"}),
        },
        "extractor": extractor_name,
        "demos": {**{task: recipes[task][0] for task in BIMANUAL_TASKS}, comparison: comparison_demos},
        "eval_episodes": args.eval_episodes,
        "runs": runs,
        "commands": commands,
        "seeds": {"demos": f"{DEFAULT_SEED}..", "eval": f"{compared['act'].task.seed}.."},
    }
    result = repo_relative(result, ROOT)
    write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))


def task_and_variant(entry: str) -> tuple[str, str]:
    """`task` or `task:variant` of BIMANUAL_TASKS."""
    task, _, variant = entry.partition(":")
    return task, variant or BIMANUAL_VARIANT


def run_name(entry: str) -> str:
    """The folder-name form of a BIMANUAL_TASKS entry."""
    return entry.replace(":", "_")


if __name__ == "__main__":
    main()
