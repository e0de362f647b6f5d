"""An adapted head driven by LeRobot's own `lerobot-record` on the simulated robot, against
`uniact-adapt eval` on the same seeds (issue: from simulation to a real robot through LeRobot).

    make demo                                    # the AIRBOT head this compares (runs/demo/airbot)
    python -m benchmarks.lerobot_bridge --json   # writes benchmarks/results/lerobot_bridge.json
    python -m benchmarks.lerobot_bridge --episodes 2 --work /tmp/bridge --results /tmp/bridge.json

Both paths run one process, one after the other (not side by side, so their latencies compare):
`uniact-adapt export` → `lerobot-record --robot.type=uniact_sim --policy.path=EXPORTED` (episodes
of the task's step budget at `--fps`; each episode's outcome from the robot's results file), then `uniact-adapt eval --workers 1`. Latency: observation → action per step, the
LeRobot path's measured by the simulated robot (LeRobot's frame building, processors, the plugin
policy and its envelope), ours by `eval` (Policy.act). Seeds: task.yaml's eval seed onward.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_EPISODES = 2  # success within 2 episodes of each other
TARGET_OVERHEAD_MS = 5.0  # per step


def run(command: list[str]) -> subprocess.CompletedProcess:
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"failed: {' '.join(command)}\n{done.stderr[-3000:]}")
    return done


def instruction(workspace) -> str:
    """The task's instruction, which LeRobot hands the policy as the episode's task."""
    env = workspace.sim_env(cameras=[])
    try:
        env.reset(workspace.task.seed)
        return env.instruction
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workspace", type=Path, default=ROOT / "runs/demo/airbot")
    parser.add_argument("--head", type=Path, default=ROOT / "runs/demo/airbot/heads/uniact-mini")
    parser.add_argument("--episodes", type=int, default=50)
    # Each send_action is one control tick of the simulation, whatever the loop's rate; a rate the
    # loop keeps on a loaded 2-core machine gives every episode the task's whole step budget.
    parser.add_argument("--fps", type=float, default=10.0, help="lerobot-record's --dataset.fps")
    parser.add_argument("--work", type=Path, default=ROOT / "runs/bench-lerobot-bridge")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks/results/lerobot_bridge.json")
    parser.add_argument("--json", action="store_true", help="write the results file")
    args = parser.parse_args()

    from benchmarks.benchmark_setup import repo_relative
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.evaluation import wilson_interval
    from uniact_adapt.workspace import load_workspace

    if not (args.head.is_dir() and any(args.head.glob("*.json"))):
        raise SystemExit(f"{args.head}: no trained head; `make demo` trains the one this benchmark compares")
    workspace = load_workspace(args.workspace)
    episode_time_s = workspace.task.max_steps / args.fps
    if args.work.exists():
        shutil.rmtree(args.work)
    args.work.mkdir(parents=True)
    exported, episodes_file, rollouts = args.work / "exported", args.work / "episodes.jsonl", args.work / "rollouts"
    cli = [sys.executable, "-m", "uniact_adapt_cli.main"]
    commands = {
        "export": cli + ["export", str(args.workspace), "--head", str(args.head), "--out", str(exported)],
        "lerobot_record": [
            sys.executable,
            "-m",
            "lerobot.scripts.lerobot_record",
            "--robot.type=uniact_sim",
            f"--robot.workspace={args.workspace}",
            f"--robot.results={episodes_file}",
            f"--robot.episode_time_s={episode_time_s:g}",
            f"--policy.path={exported}",
            "--dataset.repo_id=local/eval_uniact_bridge",
            f"--dataset.root={rollouts}",
            f"--dataset.fps={args.fps:g}",
            f"--dataset.episode_time_s={episode_time_s:g}",
            "--dataset.reset_time_s=0",
            f"--dataset.num_episodes={args.episodes}",
            f"--dataset.single_task={instruction(workspace)}",
            "--dataset.push_to_hub=false",
            "--display_data=false",
            "--play_sounds=false",
        ],
        "eval": cli + ["eval", str(args.workspace), "--head", str(args.head), "--episodes", str(args.episodes), "--workers", "1", "--json"],
    }
    seconds = {}
    for stage in ("export", "lerobot_record", "eval"):
        print(f"[{stage}] {' '.join(commands[stage])}", flush=True)
        started = time.perf_counter()
        done = run(commands[stage])
        seconds[stage] = round(time.perf_counter() - started, 1)
        if stage == "eval":
            ours = json.loads(done.stdout.strip().splitlines()[-1])

    outcomes = [json.loads(line) for line in episodes_file.read_text().splitlines()]
    ours_per_episode = {e["seed"]: e for e in json.loads(Path(ours["results_file"]).read_text())["per_episode"]}
    lerobot_successes = sum(o["success"] for o in outcomes)
    ours_successes = sum(e["success"] for e in ours_per_episode.values())
    lerobot_latency = sum(o["latency_ms"] * o["steps"] for o in outcomes) / sum(o["steps"] for o in outcomes)
    overhead = lerobot_latency - ours["latency_ms"]
    difference = abs(lerobot_successes - ours_successes)
    result = {
        "workspace": str(args.workspace),
        "head": str(args.head),
        "episodes": args.episodes,
        "first_seed": workspace.task.seed,
        "fps": args.fps,
        "control_rate_hz": workspace.robot.control_rate_hz,
        "max_steps": workspace.task.max_steps,
        "episode_time_s": episode_time_s,
        "commands": {stage: " ".join(command) for stage, command in commands.items()},
        "seconds": seconds,
        "lerobot_record": {
            "success_rate": lerobot_successes / len(outcomes),
            "ci95": [round(bound, 4) for bound in wilson_interval(lerobot_successes, len(outcomes))],
            "episodes": len(outcomes),
            "steps_per_episode": {"min": min(o["steps"] for o in outcomes), "max": max(o["steps"] for o in outcomes)},
            "latency_ms": round(lerobot_latency, 3),
            "refused_steps": sum(o["refused_steps"] for o in outcomes),
        },
        "uniact_eval": {
            "success_rate": ours["success_rate"],
            "ci95": ours["ci95"],
            "episodes": ours["episodes"],
            "latency_ms": ours["latency_ms"],
        },
        "same_outcome_seeds": sum(
            o["success"] == ours_per_episode[o["seed"]]["success"] for o in outcomes if o["seed"] in ours_per_episode
        ),
        "success_difference_episodes": difference,
        "latency_overhead_ms": round(overhead, 3),
        "targets": {
            "success_within_episodes": TARGET_EPISODES,
            "overhead_ms_at_most": TARGET_OVERHEAD_MS,
            "met": difference <= TARGET_EPISODES and overhead <= TARGET_OVERHEAD_MS,
        },
    }
    result = repo_relative(result, ROOT)
    print(json.dumps(result, indent=2))
    if args.json:
        write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.results}")


if __name__ == "__main__":
    main()
