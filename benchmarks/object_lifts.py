"""Where closed-loop episodes fail: how high the policy lifted each object of the scene, and how far
it moved it, per evaluation episode.

    .venv/bin/python benchmarks/object_lifts.py WORKSPACE --head HEADS [--episodes 6] [--execution open_loop] [--json]

Runs the workspace's task like `uniact-adapt eval` (same seeds, the head's execution unless
`--execution` is given) and records, for every body but the robot and the table, its highest rise
above its start and its final horizontal displacement. An object never lifted points at a failed
grasp; one lifted and moved far but the episode failed points at a later stage. Nothing is
written unless `--results` is given.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspace", type=Path)
    parser.add_argument("--head", type=Path, required=True, help="head checkpoint folder")
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--execution", choices=("replan", "open_loop", "ensemble"), default=None)
    parser.add_argument("--results", type=Path, default=None, help="also write the JSON here")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    import pybullet as p
    import torch

    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.errors import UniactError
    from uniact_adapt.policy import Policy
    from uniact_adapt.sim.env import SimEnv
    from uniact_adapt.workspace import load_workspace

    torch.set_num_threads(1)
    try:
        workspace = load_workspace(args.workspace)
        policy = Policy.load(workspace, args.head, execution=args.execution)
    except UniactError as error:
        raise SystemExit(f"error: {error}")
    task = workspace.task
    env = SimEnv.from_workspace(workspace, cameras=policy.metadata.head.cameras)
    episodes = []
    try:
        for seed in range(task.seed, task.seed + args.episodes):
            observation = env.reset(seed)
            policy.reset()
            scene, client = env.scene, env.scene.client
            objects = [b for b in (p.getBodyUniqueId(i, physicsClientId=client) for i in range(p.getNumBodies(physicsClientId=client)))
                       if b not in (scene.table, env.robot.body)]
            # The task episode's fields name its bodies (`cup`, `plate`); distractors keep their ids.
            names = {value: name for name, value in vars(env.episode).items() if isinstance(value, int) and value in objects}
            start = {b: scene.pose(b)[0].copy() for b in objects}
            rise = dict.fromkeys(objects, 0.0)
            success = False
            for _ in range(task.max_steps):
                result = env.step(policy.act({"images": observation.images, "proprio": observation.state, "instruction": env.instruction}))
                observation, success = result.observation, result.success
                for b in objects:
                    rise[b] = max(rise[b], float(scene.pose(b)[0][2] - start[b][2]))
                if success:
                    break
            episodes.append({"seed": seed, "success": success, "objects": [
                {"object": names.get(b, f"body {b}"), "max_rise_m": round(rise[b], 4),
                 "moved_m": round(float(np.linalg.norm(scene.pose(b)[0][:2] - start[b][:2])), 4)} for b in objects]})
    finally:
        env.close()
    result = {"workspace": str(args.workspace), "head": str(args.head), "task": task.task, "variant": task.variant,
              "execution": policy.execution_settings, "episodes": episodes,
              "command": "python benchmarks/object_lifts.py " + " ".join(sys.argv[1:])}
    if args.results:
        write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
