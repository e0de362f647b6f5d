"""Probe: what a URDF arm's wrist camera does to its head. Copies a workspace that
`benchmarks/new_arms.py` made, changes only the wrist view, then trains and evaluates the
workspace's default head through the CLI:

- `--primary-only`: head.yaml reads the primary camera alone (same demos);
- `--wrist-mount BACK SIDE`: robot.yaml's wrist camera sits BACK m behind the TCP and SIDE m to
  its side instead of the templates' 0.12 and 0.05 (the demos are recollected, same seeds and noise).

    python research/probes/wrist_view.py runs/bench-new-arms/baxter_left_arm --primary-only --out runs/wrist-view/baxter-primary
    python research/probes/wrist_view.py runs/bench-new-arms/baxter_left_arm --wrist-mount 0.25 0.12 --out runs/wrist-view/baxter-far
    python research/probes/wrist_view.py runs/bench-new-arms/airbot --primary-only --out runs/wrist-view/airbot-primary

research/log.md (2026-12-23, the wrist camera on the URDF arms) quotes what these gave.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

CLI = [sys.executable, "-m", "uniact_adapt_cli.main"]


def run(*args: str) -> dict:
    done = subprocess.run([*CLI, *args, "--json"], capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"{args[0]} failed")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arm", type=Path, help="an arm's folder of benchmarks/new_arms.py (workspace/ and demos/)")
    view = parser.add_mutually_exclusive_group(required=True)
    view.add_argument("--primary-only", action="store_true")
    view.add_argument("--wrist-mount", type=float, nargs=2, metavar=("BACK", "SIDE"))
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--demos", type=int, default=100, help="recollected with --wrist-mount")
    parser.add_argument("--steps", type=int, default=None, help="train --steps (default: the workspace's recipe)")
    parser.add_argument("--episodes", type=int, default=50)
    args = parser.parse_args()
    workspace, demos = args.out / "workspace", args.arm / "demos"
    shutil.copytree(args.arm / "workspace", workspace, ignore=shutil.ignore_patterns("check"))
    if args.primary_only:
        head = yaml.safe_load((workspace / "head.yaml").read_text())
        (workspace / "head.yaml").write_text(yaml.safe_dump({**head, "backbone_cameras": [head["extractor_camera"]]}, sort_keys=False))
    else:
        robot = yaml.safe_load((workspace / "robot.yaml").read_text())
        back, side = args.wrist_mount
        for camera in robot["cameras"]:
            if camera["name"] == "wrist":
                camera["position"] = [0.0, side, -back]
        (workspace / "robot.yaml").write_text(yaml.safe_dump(robot, sort_keys=False))
        demos = args.out / "demos"
        run("collect", str(workspace), "--episodes", str(args.demos), "--workers", "2", "--out", str(demos))
    heads = args.out / "heads"
    steps = ["--steps", str(args.steps)] if args.steps is not None else []
    run("train", str(workspace), "--dataset", str(demos), "--out", str(heads), *steps, "--seed", "0")
    report = run("eval", str(workspace), "--head", str(heads), "--episodes", str(args.episodes), "--workers", "2")
    print(
        json.dumps(
            {
                "arm": str(args.arm),
                "primary_only": args.primary_only,
                "wrist_mount": args.wrist_mount,
                "success_rate": report["success_rate"],
                "episodes": report["episodes"],
                "results_file": report["results_file"],
            }
        )
    )


if __name__ == "__main__":
    main()
