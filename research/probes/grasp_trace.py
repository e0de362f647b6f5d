"""Probe: what an adapted head does around its grasp, step by step, in its workspace's task: the
gripper command and opening (0 closed, 1 open), the first object's height, its horizontal
distance from the TCP and its position in the TCP frame (along the closing axis, across the
fingers, along the approach) (how docs/your-own-robot.md saw the SO-101's cube squeezed or slipping out,
and Baxter's head hovering when its region was 0.30 x 0.40 m).

    python research/probes/grasp_trace.py runs/bench-new-arms/so101/workspace runs/bench-new-arms/so101/heads --seeds 100000 100002
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from uniact_adapt.policy import Policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspace", type=Path)
    parser.add_argument("heads", type=Path)
    parser.add_argument("--seeds", type=int, nargs="+", default=[100000, 100002, 100003])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--every", type=int, default=8, help="print every Nth step")
    args = parser.parse_args()
    torch.set_num_threads(1)
    policy = Policy.load(args.workspace, args.heads)
    env = policy.workspace.sim_env(cameras=policy.metadata.head.cameras)
    tcp_frame = env.spec.arms[0].tcp_frame
    for seed in args.seeds:
        observation = env.reset(seed)
        policy.reset()
        print(f"seed {seed}")
        for step in range(args.steps):
            action = policy.act({"images": observation.images, "proprio": observation.state, "instruction": env.instruction})
            result = env.step(action)
            observation = result.observation
            cube = np.asarray(env.episode.object_centres()[0])
            tcp, rotation = env.robot.frame_pose(tcp_frame)
            # The cube in the TCP frame: x the fingers' closing axis, y across the fingers, z the approach.
            in_tcp = np.asarray(rotation).T @ (cube - np.asarray(tcp))
            if step % args.every == 0 or result.success:
                print(
                    f"  step {step:3d}  gripper command {action[-1]:5.2f}  opening {observation.state[-1]:5.2f}  "
                    f"cube height {cube[2]:.3f}  cube-TCP horizontal {np.linalg.norm(cube[:2] - np.asarray(tcp)[:2]):.3f}  "
                    f"cube in TCP frame (closing, across, approach) {in_tcp[0]:+.3f} {in_tcp[1]:+.3f} {in_tcp[2]:+.3f}"
                )
            if result.success:
                print("  success")
                break
    env.close()


if __name__ == "__main__":
    main()
