"""Arms no template covers, through the CLI only, as a user would bring them up (issue: your own
robot, end to end), against the AIRBOT template with the same recipe and demo count:

    new-robot --urdf … → check → collect N → train (the workspace's default head) → eval M

    python -m benchmarks.new_arms --json                   # writes benchmarks/results/new_arms.json
    python -m benchmarks.new_arms --demos 2 --eval-episodes 1 --steps 20 --work /tmp/arms-quick --results /tmp/arms-quick.json

An arm stops at the first stage that refuses it, and its row says which and why (the command's
one-line error). `train` runs each workspace's own recipe (head.yaml's `vision_backbone`) unless
`--steps` is given. Every stage's output is kept in `<work>/<arm>/`; a rerun makes the workspace
again and reuses each finished stage whose workspace files (hashed) and settings are unchanged:
the demos are keyed on the files `collect` reads (not head.yaml or README.md), a head on all of
them and on the training recipe.
Seeds: demos 0..N-1, training 0, eval 100000.. (task.yaml).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# name → new-robot arguments (a template name, or --urdf and what it needs); the URDFs ship with
# example-robot-data: the SO-101 has five arm joints and one revolute jaw against a fixed one,
# Baxter's left arm seven joints and two prismatic fingers (the whole robot's URDF, the other arm
# and the head left as they are), the Talos left arm six joints and a revolute jaw.
ARMS = {
    "airbot": ["airbot", "--interface", "abs_joint"],
    "so101": [
        "so101",
        "--interface",
        "abs_joint",
        "--urdf",
        "example-robot-data://so_arm_description/urdf/so101.urdf",
        "--tcp-frame",
        "gripper_frame_link",
        "--arm-joints",
        "shoulder_pan,shoulder_lift,elbow_flex,wrist_flex,wrist_roll",
        "--gripper-joints",
        "gripper",
    ],
    "baxter_left_arm": [
        "baxter_left_arm",
        "--interface",
        "abs_joint",
        "--urdf",
        "example-robot-data://baxter_description/urdf/baxter.urdf",
        "--tcp-frame",
        "left_gripper",
        "--arm-joints",
        "left_s0,left_s1,left_e0,left_e1,left_w0,left_w1,left_w2",
        "--gripper-joints",
        "l_gripper_l_finger_joint,l_gripper_r_finger_joint",
    ],
    "talos_left_arm": [
        "talos_left_arm",
        "--interface",
        "abs_joint",
        "--urdf",
        "example-robot-data://talos_data/robots/talos_left_arm.urdf",
        "--tcp-frame",
        "gripper_left_fingertip_3_link",
        "--arm-joints",
        ",".join(f"arm_left_{i}_joint" for i in range(2, 8)),
        "--gripper-joints",
        "gripper_left_joint",
    ],
}
TARGET_GAP = 0.15  # each new arm within 15 points of the AIRBOT's success


def uniact(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uniact_adapt_cli.main", *args], capture_output=True, text=True)


def resolved(arguments: list[str]) -> list[str]:
    """new-robot arguments with `example-robot-data://` URDFs as the files a user would pass."""
    from uniact_adapt.robot.urdf import resolve_urdf

    return [str(resolve_urdf(a, ".")) if a.startswith("example-robot-data://") else a for a in arguments]


def scaffold_in_process(arm: str, folder: Path) -> Path:
    """new-robot for one of ARMS, called in this process (for benchmarks that patch the toolkit)."""
    from uniact_adapt.scaffold import UrdfArm, new_robot

    args = resolved(ARMS[arm])
    options = dict(zip(args[1::2], args[2::2]))
    if "--urdf" not in options:
        return new_robot(args[0], interface=options.get("--interface"), out=folder)
    urdf = UrdfArm(
        Path(options["--urdf"]), options["--tcp-frame"], options["--arm-joints"].split(","), options["--gripper-joints"].split(",")
    )
    return new_robot(args[0], interface=options["--interface"], urdf=urdf, out=folder)


def run_arm(
    name: str, folder: Path, demos: int, eval_episodes: int, steps: int | None, extractor: str, workers: int, dart_noise: float | None
) -> dict:
    """Every stage for one arm; stops at the first that fails, saying why."""
    from benchmarks.benchmark_setup import reuse_or_run

    folder.mkdir(parents=True, exist_ok=True)
    workspace = folder / "workspace"
    row: dict = {"arm": name, "commands": []}

    def stage(key: str, args: list[str], settings: dict, output: Path | None = None, fresh: bool = False) -> dict | None:
        row["commands"].append("uniact-adapt " + " ".join(args))

        def run() -> dict:
            done = uniact(*args)
            last = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else ""
            return {
                "returncode": done.returncode,
                "json": json.loads(last) if last.startswith("{") else None,
                "error": done.stderr.strip().splitlines()[-1] if done.returncode and done.stderr.strip() else None,
            }

        result = run() if fresh else reuse_or_run(folder / f"{key}.json", settings, run, output)
        row[key] = result
        if result["returncode"] != 0:
            row["stopped_at"] = key
            return None
        return result

    # new-robot always runs (seconds): every later stage is keyed on what it wrote, so a change to
    # the toolkit that changes the workspace reruns them, and one that does not reuses them.
    if stage("new_robot", ["new-robot", *resolved(ARMS[name]), "--out", str(workspace), "--force"], {}, fresh=True) is None:
        return row
    made = {"workspace_sha256": _workspace_digest(workspace)}
    # Demos depend on the robot, task and features, not on the head that will read them, so a
    # change of head recipe reuses them.
    scene = {"workspace_sha256": _workspace_digest(workspace, skip=HEAD_ONLY_FILES)}
    # check exits 1 unless the task runs and its expert succeeds on 90% of the seeds: the bar.
    if stage("check", ["check", str(workspace), "--seeds", "10", "--json"], {**made, "seeds": 10}) is None:
        return row
    dataset = folder / "demos"
    # Workers change how fast, not what: collect and eval give the results of one process.
    dart = ["--dart-noise", str(dart_noise)] if dart_noise is not None else []  # else task.yaml's
    noise = {"dart_noise": dart_noise} if dart_noise is not None else {}
    if (
        stage(
            "collect",
            [
                "collect",
                str(workspace),
                "--episodes",
                str(demos),
                "--out",
                str(dataset),
                "--resume",
                "--workers",
                str(workers),
                *dart,
                "--json",
            ],
            {**scene, "demos": demos, **noise},
            dataset,
        )
        is None
    ):
        return row
    heads = folder / "heads"
    recipe = {"train": _train_recipe(workspace, steps)}
    row["train_recipe"] = recipe["train"]
    if (
        stage(
            "train",
            [
                "train",
                str(workspace),
                "--dataset",
                str(dataset),
                "--out",
                str(heads),
                "--extractor",
                extractor,
                *(["--steps", str(steps)] if steps is not None else []),
                "--seed",
                "0",
                "--json",
            ],
            {**made, "demos": demos, **recipe, **noise},
            heads,
        )
        is None
    ):
        return row
    stage(
        "eval",
        ["eval", str(workspace), "--head", str(heads), "--episodes", str(eval_episodes), "--workers", str(workers), "--json"],
        {**made, "demos": demos, **recipe, "eval_episodes": eval_episodes, **noise},
    )
    return row


def _train_recipe(workspace: Path, steps: int | None) -> dict:
    """What `train` will do with this workspace: part of the key of a trained head, so that a change
    of the default recipe retrains."""
    from uniact_adapt.training.trainer import TrainConfig
    from uniact_adapt.workspace import load_workspace

    return TrainConfig.defaults_for(load_workspace(workspace).head, steps=steps).recipe()


# What `collect` does not read: the head's config and the workspace's own instructions.
HEAD_ONLY_FILES = ("head.yaml", "README.md")


def _workspace_digest(workspace: Path, skip: tuple[str, ...] = ()) -> str:
    """SHA-256 over a workspace's files (its YAML files and its URDF copy with meshes), less `skip`."""
    digest = hashlib.sha256()
    for file in sorted(
        f
        for f in workspace.rglob("*")
        if f.is_file() and "check" not in f.relative_to(workspace).parts and f.relative_to(workspace).as_posix() not in skip
    ):
        digest.update(file.relative_to(workspace).as_posix().encode() + b"\0" + file.read_bytes())
    return digest.hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-new-arms")
    parser.add_argument("--arms", nargs="+", default=list(ARMS), choices=list(ARMS))
    parser.add_argument("--demos", type=int, default=100)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--steps", type=int, default=None, help="train --steps (default: each workspace's recipe)")
    parser.add_argument("--extractor", default=None, help="default: uniact-mini if shipped, else uniact-mini-random")
    parser.add_argument("--workers", type=int, default=2, help="collect and eval processes")
    parser.add_argument(
        "--dart-noise",
        type=float,
        default=None,
        help="collect --dart-noise of every arm (default: each workspace's task.yaml; 0: plain demos)",
    )
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "new_arms.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("UNIACT_ADAPT_CACHE", str(args.work / "feature-cache"))

    from benchmarks.benchmark_setup import default_extractor_name, repo_relative
    from uniact_adapt.config import write_text_atomic

    extractor = default_extractor_name(args.extractor)
    rows = [
        run_arm(name, args.work / name, args.demos, args.eval_episodes, args.steps, extractor, args.workers, args.dart_noise)
        for name in args.arms
    ]
    for row in rows:
        row["success_rate"] = row["eval"]["json"]["success_rate"] if "eval" in row and not row.get("stopped_at") else None
    success = {row["arm"]: row["success_rate"] for row in rows}
    airbot = success.get("airbot")
    for row in rows:
        if row["arm"] != "airbot" and airbot is not None:
            row["within_target"] = row["success_rate"] is not None and row["success_rate"] >= airbot - TARGET_GAP
    results = repo_relative(
        {
            "extractor": extractor,
            "demos": args.demos,
            "eval_episodes": args.eval_episodes,
            "dart_noise": args.dart_noise,
            "target": f"each arm within {TARGET_GAP * 100:.0f} points of the AIRBOT's success",
            "rows": rows,
        },
        ROOT,
    )
    write_text_atomic(args.results, json.dumps(results, indent=2) + "\n")
    if args.json:
        print(json.dumps({"results": str(args.results), "success": success}))
    else:
        for row in rows:
            print(f"{row['arm']}: success {row['success_rate']}; stopped at {row.get('stopped_at') or 'eval'}")


if __name__ == "__main__":
    main()
