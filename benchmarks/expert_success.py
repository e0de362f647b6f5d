"""Scripted-expert success of every task x variant x template robot it supports.

    .venv/bin/python -m benchmarks.expert_success --json                  # all, 50 seeds each
    .venv/bin/python -m benchmarks.expert_success --tasks lift push --robots panda z1 --seeds 10

Each row runs the task's expert for seeds 0 .. N-1 through the workspace's control interface
(the template's abs_joint unless --interface), headless with no camera rendered (the outcome
does not depend on rendering), and counts the successes and the control steps the joint speed
envelope had to clamp (an expert should need none). Rows run in `--workers` processes.

Writes benchmarks/results/expert_success.json (atomically, or --results) when every row ran 50 seeds
or more: a run of some rows (--tasks / --robots) replaces those rows and keeps the others, and
the file lists every command that produced its rows. With --json it prints the same object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from uniact_adapt.config import write_text_atomic
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.urdf import resolve_urdf
from uniact_adapt.scaffold import new_robot
from uniact_adapt.sim.env import robot_geometry
from uniact_adapt.sim.tasks import get_task, task_names
from uniact_adapt.templates import load_template, template_dir, template_names
from uniact_adapt.workspace import load_workspace

RESULTS = Path(__file__).resolve().parent / "results" / "expert_success.json"
TARGET = 0.95


def rows_to_run(tasks: list[str], robots: list[str]) -> list[tuple[str, str, str]]:
    """(task, variant, robot) for every supported combination."""
    rows = []
    for name in tasks:
        task = get_task(name)
        for robot in robots:
            spec, task_config = load_template(robot)
            kinematics = RobotKinematics(spec, resolve_urdf(spec.urdf, template_dir(robot)))
            if task.refusal(robot_geometry(spec, kinematics, task_config)) is None:
                rows += [(name, variant, robot) for variant in task.variants]
    return rows


def run_row(task: str, variant: str, robot: str, seeds: int, interface: str | None) -> dict:
    with tempfile.TemporaryDirectory() as scratch:
        workspace = load_workspace(new_robot(robot, interface=interface, out=Path(scratch) / robot))
        env = workspace.sim_env(task=task, variant=variant, cameras=[])
        started = time.monotonic()
        successes, clamped, steps, failed = 0, 0, 0, []
        try:
            for seed in range(seeds):
                env.reset(seed)
                success = False
                for action in env.expert_actions():
                    result = env.step(action)
                    success, clamped, steps = result.success, clamped + result.command.clamped, steps + 1
                successes += success
                if not success:
                    failed.append(seed)
        finally:
            env.close()
    row = {
        "task": task,
        "variant": variant,
        "robot": robot,
        "interface": workspace.robot.interface,
        "seeds": seeds,
        "successes": successes,
        "success_rate": round(successes / seeds, 4),
        "failed_seeds": failed,
        "clamped_steps": clamped,
        "mean_steps": round(steps / seeds, 1),
        "seconds_per_episode": round((time.monotonic() - started) / seeds, 3),
    }
    print(f"{task}/{variant} on {robot}: {successes}/{seeds}", file=sys.stderr, flush=True)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50, help="Seeds per task x variant x robot.")
    parser.add_argument("--tasks", nargs="+", default=None, help="Tasks to run (default: all).")
    parser.add_argument("--robots", nargs="+", default=None, help="Template robots to run (default: all).")
    parser.add_argument("--interface", default=None, help="Control interface of every workspace (default: each template's).")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--results", type=Path, default=RESULTS, help="where the results JSON goes")
    parser.add_argument("--json", action="store_true", help="Print one JSON object.")
    args = parser.parse_args()
    rows = rows_to_run(args.tasks or task_names(), args.robots or template_names())
    started = time.monotonic()
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(run_row, *row, args.seeds, args.interface) for row in rows]
        results = [future.result() for future in futures]
    command = " ".join(["python -m benchmarks.expert_success", *sys.argv[1:]])
    out = args.results
    # A run of some rows (e.g. after fixing one task) replaces those rows of the results, keeps the others.
    previous = json.loads(out.read_text()) if out.exists() and (args.tasks or args.robots) else {"rows": [], "commands": []}
    fresh = {row_key(r) for r in results}
    merged = [r for r in previous["rows"] if row_key(r) not in fresh] + results
    below = [f"{r['task']}/{r['variant']} on {r['robot']} ({r['interface']})" for r in merged if r["success_rate"] < TARGET]
    summary = {
        "commands": previous["commands"] + [command],
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "target": TARGET,
        "rows": sorted(merged, key=row_key),
        "min_success_rate": min(r["success_rate"] for r in merged),
        "below_target": below,
        "wall_seconds_last_command": round(time.monotonic() - started, 1),
    }
    if args.seeds >= 50:  # the committed numbers are 50-seed numbers; a quicker check only prints
        write_text_atomic(out, json.dumps(summary, indent=2) + "\n")
    if args.json:
        print(json.dumps(summary))
    else:
        for r in results:
            print(f"{r['task']:>14} {r['variant']:>5} {r['robot']:>16}: {r['successes']}/{r['seeds']}  clamped {r['clamped_steps']}")
    sys.exit(1 if below else 0)


def row_key(row: dict) -> tuple[str, str, str, str]:
    return row["task"], row["variant"], row["robot"], row["interface"]


if __name__ == "__main__":
    main()
