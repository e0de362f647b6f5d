"""Probe: are a dataset's grasp postures a smooth function of the grasp pose? Per episode, the joint
command where the gripper command first drops below 0.5, against the TCP position and finger yaw
there (forward kinematics); prints each joint's spread and what is left of it after a quadratic
fit. A redundant arm whose expert picks unrelated null-space postures would leave a large
residual (Baxter's left arm: 0.003-0.04 rad, so it does not; docs/your-own-robot.md).

    python research/probes/grasp_pose_fit.py runs/bench-new-arms/baxter_left_arm/workspace runs/bench-new-arms/baxter_left_arm/demos
"""

from __future__ import annotations

import argparse
import glob
from pathlib import Path

import numpy as np
import pandas as pd

from uniact_adapt.workspace import load_workspace


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspace", type=Path)
    parser.add_argument("dataset", type=Path)
    args = parser.parse_args()
    kinematics = load_workspace(args.workspace).kinematics().arms[0]
    frames = pd.concat([pd.read_parquet(f) for f in sorted(glob.glob(str(args.dataset / "data" / "*" / "*.parquet")))])
    poses, postures = [], []
    for _, episode in frames.groupby("episode_index"):
        actions = np.stack(episode["action"].values)
        closing = int(np.argmax(actions[:, -1] < 0.5))
        q = actions[closing, :-1]
        position, rotation = kinematics.fk(q)
        yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
        poses.append([*position, np.cos(2 * yaw), np.sin(2 * yaw)])  # a two-finger grasp repeats every half turn
        postures.append(q)
    pose, posture = np.asarray(poses), np.asarray(postures)
    features = np.concatenate([pose, pose[:, :3] ** 2, pose[:, [0]] * pose[:, [1]], np.ones((len(pose), 1))], axis=1)
    coefficients, *_ = np.linalg.lstsq(features, posture, rcond=None)
    print("episodes", len(pose))
    print("joint spread (std, rad)     ", posture.std(axis=0).round(3))
    print("left after a quadratic fit  ", (posture - features @ coefficients).std(axis=0).round(3))


if __name__ == "__main__":
    main()
