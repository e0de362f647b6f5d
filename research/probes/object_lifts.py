"""Where closed-loop episodes fail: how high the policy lifted each object of the scene, how far
it moved it, and where each hand was when it began to close, per evaluation episode.

    .venv/bin/python research/probes/object_lifts.py WORKSPACE --head HEADS [--episodes 6] [--execution open_loop] [--json]
    .venv/bin/python research/probes/object_lifts.py WORKSPACE --expert [--episodes 6] [--json]   # the scripted expert, for reference

Runs the workspace's task like `uniact-adapt eval` (same seeds, the head's execution unless
`--execution` is given; or the task's expert) and records, for every body but the robot and the
table, its highest rise above its start and its final horizontal displacement. An object never
lifted points at a failed grasp; one lifted and moved far but the episode failed points at a later
stage. `grasps`: for each arm, at the first step its measured gripper opening falls below 0.9, the
object nearest its TCP and the TCP's offset from that object's centre in mm, along the fingers'
opening axis (the TCP frame's x), across it (y) and up (world z); set against the expert's, they
show how far off the policy closes. Nothing is written unless `--results` is given.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

CLOSING_OPENING = 0.9  # measured opening (1 open, 0 closed) below which a hand counts as closing


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspace", type=Path)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--head", type=Path, help="head checkpoint folder")
    source.add_argument("--expert", action="store_true", help="run the task's scripted expert instead of a head")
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
    from uniact_adapt.workspace import load_workspace

    torch.set_num_threads(1)
    try:
        workspace = load_workspace(args.workspace)
        policy = None if args.expert else Policy.load(workspace, args.head, execution=args.execution)
    except UniactError as error:
        raise SystemExit(f"error: {error}") from None
    task = workspace.task
    env = workspace.sim_env(cameras=[] if policy is None else policy.metadata.head.cameras)

    def actor():
        """A function from each new observation to the next action (None once the expert is done)."""
        if policy is None:
            actions = env.expert_actions()
            return lambda _observation: next(actions, None)
        policy.reset()
        return lambda observation: policy.act({"images": observation.images, "proprio": observation.state, "instruction": env.instruction})

    episodes = []
    try:
        for seed in range(task.seed, task.seed + args.episodes):
            observation = env.reset(seed)
            scene, robot, client = env.scene, env.robot, env.scene.client
            objects = [
                b
                for b in (p.getBodyUniqueId(i, physicsClientId=client) for i in range(p.getNumBodies(physicsClientId=client)))
                if b not in (scene.table, robot.body)
            ]
            # The task episode's fields name its bodies (`cup`, `plate`); distractors keep their ids.
            names = {value: name for name, value in vars(env.episode).items() if isinstance(value, int) and value in objects}
            start = {b: scene.pose(b)[0].copy() for b in objects}
            rise = dict.fromkeys(objects, 0.0)
            grasps: dict[int, dict] = {}
            opening = robot.gripper_openings()
            success = False
            act = actor()
            for _ in range(task.max_steps):
                action = act(observation)
                if action is None:
                    break
                result = env.step(action)
                observation, success = result.observation, result.success
                for b in objects:
                    rise[b] = max(rise[b], float(scene.pose(b)[0][2] - start[b][2]))
                previous, opening = opening, robot.gripper_openings()
                for arm, spec in enumerate(robot.spec.arms):
                    if arm not in grasps and previous[arm] >= CLOSING_OPENING > opening[arm]:
                        grasps[arm] = closing_offset(scene, robot.frame_pose(spec.tcp_frame), objects, names)
                if success:
                    break
            episodes.append(
                {
                    "seed": seed,
                    "success": success,
                    "objects": [
                        {
                            "object": names.get(b, f"body {b}"),
                            "max_rise_m": round(rise[b], 4),
                            "moved_m": round(float(np.linalg.norm(scene.pose(b)[0][:2] - start[b][:2])), 4),
                        }
                        for b in objects
                    ],
                    "grasps": [{"arm": robot.spec.arms[arm].name, **grasps[arm]} for arm in sorted(grasps)],
                }
            )
    finally:
        env.close()
    result = {
        "workspace": str(args.workspace),
        "head": None if policy is None else str(args.head),
        "task": task.task,
        "variant": task.variant,
        "execution": "expert" if policy is None else policy.execution_settings,
        "episodes": episodes,
        "command": "python research/probes/object_lifts.py " + " ".join(sys.argv[1:]),
    }
    if args.results:
        write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))


def closing_offset(scene, tcp_pose, objects: list[int], names: dict[int, str]) -> dict:
    """The object nearest the TCP and the TCP's offset from its centre, in mm."""
    tcp, rotation = tcp_pose
    nearest = min(objects, key=lambda b: float(np.linalg.norm(scene.pose(b)[0] - tcp)))
    offset = tcp - scene.pose(nearest)[0]
    return {
        "object": names.get(nearest, f"body {nearest}"),
        "tcp_offset_mm": {
            "finger_axis": round(float(rotation[:, 0] @ offset) * 1000, 1),
            "across": round(float(rotation[:, 1] @ offset) * 1000, 1),
            "up": round(float(offset[2]) * 1000, 1),
        },
    }


if __name__ == "__main__":
    main()
