"""Benchmark of simulation and demonstration collection (issue 3's numbers).

    .venv/bin/python -m benchmarks.collection --json

1. Expert success of every task x variant x supported template robot, over `--seeds` seeds
   (no rendering: the outcome does not depend on it).
2. Time and peak memory to collect `--demos` AIRBOT stack_cube (easy) demonstrations with one
   camera at the template's resolution and `--workers` processes, measured on the CLI's code
   path in a fresh process: wall time including start-up, CPU time (all processes), and
   ru_maxrss of the parent (which writes the dataset) and of the largest worker. Other load on
   the machine inflates the wall time; the load average before the run is recorded with it.
3. Those demonstrations relabelled into abs_joint, rel_joint, abs_eef and rel_eef and replayed
   through a workspace of that interface: success rate per interface.

Writes benchmarks/results/collection.json (atomically) and, with --json, prints the same object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from uniact_adapt.collect import rollout_expert
from uniact_adapt.config import write_text_atomic
from uniact_adapt.data.relabel import relabel
from uniact_adapt.replay import replay
from uniact_adapt.scaffold import new_robot
from uniact_adapt.sim.env import robot_geometry
from uniact_adapt.sim.tasks import get_task, task_names
from uniact_adapt.templates import template_names
from uniact_adapt.workspace import load_workspace

RESULTS = Path(__file__).resolve().parent / "results" / "collection.json"
INTERFACES = ["abs_joint", "rel_joint", "abs_eef", "rel_eef"]

# Runs in a fresh interpreter, like `uniact-adapt collect`; reports its own and its workers' peaks.
MEASURED_COLLECTION = """
import json, resource, sys
from uniact_adapt.collect import CollectConfig, collect
from uniact_adapt.workspace import load_workspace
workspace, out, episodes, workers = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
report = collect(load_workspace(workspace), out, CollectConfig(episodes=episodes, cameras=["primary"], workers=workers), progress=False)
print(json.dumps({
    "collect_seconds": report.seconds, "episodes": report.episodes, "failures": report.failures,
    "parent_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "worker_peak_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
}))
"""


def expert_success(workspace_dir: Path, seeds: int) -> list[dict]:
    rows = []
    for robot in template_names():
        workspace = load_workspace(new_robot(robot, out=workspace_dir / f"expert_{robot}"))
        for name in task_names():
            task = get_task(name)
            if task.refusal(robot_geometry(workspace.robot, workspace.kinematics(), workspace.task)) is not None:
                continue
            for variant in task.variants:
                env = workspace.sim_env(task=name, variant=variant, cameras=[])
                started = time.monotonic()
                records = [rollout_expert(env, seed) for seed in range(seeds)]
                env.close()
                successes = sum(r.success for r in records)
                rows.append(
                    {
                        "task": name,
                        "robot": robot,
                        "variant": variant,
                        "seeds": seeds,
                        "successes": successes,
                        "success_rate": round(successes / seeds, 4),
                        "mean_steps": round(float(np.mean([r.length for r in records])), 1),
                        "seconds_per_episode": round((time.monotonic() - started) / seeds, 3),
                    }
                )
                print(f"expert {name}/{variant} on {robot}: {successes}/{seeds}", file=sys.stderr)
    return rows


def measured_collection(workspace: Path, out: Path, demos: int, workers: int) -> dict:
    # Other work on the machine slows the wall time down, not the CPU time: record both, and the load.
    load_before = os.getloadavg()[0]
    cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.monotonic()
    result = subprocess.run(
        [sys.executable, "-c", MEASURED_COLLECTION, str(workspace), str(out), str(demos), str(workers)],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    measured = json.loads(result.stdout.strip().splitlines()[-1])
    wall = time.monotonic() - started
    cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu_after.ru_utime + cpu_after.ru_stime) - (cpu_before.ru_utime + cpu_before.ru_stime)
    return {
        "task": "stack_cube",
        "variant": "easy",
        "robot": "airbot",
        "demos": measured["episodes"],
        "workers": workers,
        "camera": "primary",
        "resolution": None,
        "failures": measured["failures"],
        "wall_seconds": round(wall, 1),
        "collect_seconds": round(measured["collect_seconds"], 1),
        "cpu_seconds": round(cpu, 1),
        "load_average_before": round(load_before, 2),
        "parent_peak_mb": round(measured["parent_peak_mb"]),
        "worker_peak_mb": round(measured["worker_peak_mb"]),
    }


def replay_success(dataset: Path, workspace_dir: Path) -> dict:
    rows = {}
    for name in INTERFACES:
        relabelled = workspace_dir / f"demos_{name}"
        relabel(dataset, name, relabelled, progress=False)
        target = load_workspace(new_robot("airbot", interface=name, out=workspace_dir / f"replay_{name}"))
        report = replay(relabelled, target, progress=False)
        rows[name] = {"episodes": report.episodes, "successes": report.successes, "success_rate": round(report.success_rate, 4)}
        print(f"replay {name}: {report.successes}/{report.episodes}", file=sys.stderr)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50, help="Seeds per task x variant x robot for expert success.")
    parser.add_argument("--demos", type=int, default=100, help="Demonstrations for the timing and replay runs.")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--results", type=Path, default=RESULTS, help="where the results JSON goes")
    parser.add_argument("--json", action="store_true", help="Print one JSON object.")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        expert = expert_success(scratch, args.seeds)
        workspace = new_robot("airbot", out=scratch / "airbot")
        collection = measured_collection(workspace, scratch / "demos", args.demos, args.workers)
        camera = load_workspace(workspace).robot.camera("primary")
        collection["resolution"] = f"{camera.width}x{camera.height}"
        replayed = replay_success(scratch / "demos", scratch)
    results = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "expert_success": expert,
        "collection": collection,
        "replay_success": replayed,
    }
    write_text_atomic(args.results, json.dumps(results, indent=2) + "\n")
    if args.json:
        print(json.dumps(results))
    else:
        c = collection
        print(
            f"{c['demos']} demos in {c['wall_seconds']} s with {c['workers']} workers; peak memory parent "
            f"{c['parent_peak_mb']} MB, worker {c['worker_peak_mb']} MB (results: {args.results})"
        )


if __name__ == "__main__":
    main()
