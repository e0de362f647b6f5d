"""Teacher-forced error of a trained head on its own demos, from decoded video and from renders.

    .venv/bin/python research/probes/teacher_forced.py WORKSPACE --demos DEMOS --head HEADS [--episodes 1] [--json]

Replays each demo episode in simulation (its recorded seed, start joints and actions) and, at every
frame, compares the head's first predicted action with the recorded one twice: once from the
frames as `train` saw them (decoded from the dataset's videos, with the recorded proprio), and
once from the simulator's raw renders and state during the replay (what `eval` feeds the policy).
A small error on both with a failing closed loop points at compounding error (the policy drifts
off the demos' states); a much larger error from renders points at a train/eval input shift
(video compression, camera or lighting differences). Also reports the pixel difference between
the two inputs per camera. Nothing is written unless `--results` is given.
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
    parser.add_argument("--demos", type=Path, required=True, help="the dataset the head was trained on")
    parser.add_argument("--head", type=Path, required=True, help="head checkpoint folder")
    parser.add_argument("--head-name", default=None)
    parser.add_argument("--episodes", type=int, default=1, help="first K demo episodes")
    parser.add_argument("--results", type=Path, default=None, help="also write the JSON here")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    import torch

    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.data.recording import read_info
    from uniact_adapt.errors import UniactError
    from uniact_adapt.policy import Policy
    from uniact_adapt.training.demos import open_demos
    from uniact_adapt.workspace import load_workspace

    torch.set_num_threads(1)
    try:
        workspace = load_workspace(args.workspace)
        demos = open_demos(args.demos, workspace)
        info = read_info(args.demos)
        policy = Policy.load(workspace, args.head, head_name=args.head_name)
    except UniactError as error:
        raise SystemExit(f"error: {error}") from None
    head = policy.metadata.head
    env = workspace.sim_env(info.task, info.variant, cameras=head.cameras, scene_config=info.scene)
    errors = {"decoded": [], "rendered": []}
    pixel_error = {camera: [] for camera in head.cameras}
    try:
        for episode, meta in zip(demos.episodes[: args.episodes], info.episodes):
            decoded = {
                camera: (demos.episode_images(episode, camera).numpy().transpose(0, 2, 3, 1) * 255).round().astype(np.uint8)
                for camera in head.cameras
            }
            observation = env.reset(meta.seed, np.array(meta.start_joints))
            for t, frame in enumerate(episode):
                recorded = demos.actions[frame]
                inputs = {
                    "decoded": {
                        "images": {c: decoded[c][t] for c in head.cameras},
                        "proprio": None if demos.proprio is None else demos.proprio[frame],
                    },
                    "rendered": {"images": observation.images, "proprio": observation.state},
                }
                for source, observed in inputs.items():
                    predicted = policy.predict_chunk({**observed, "instruction": demos.instructions[frame]})[0]
                    errors[source].append(np.abs(predicted - recorded))
                for camera in head.cameras:
                    pixel_error[camera].append(float(np.abs(observation.images[camera].astype(float) - decoded[camera][t]).mean()))
                observation = env.step(recorded).observation
    finally:
        env.close()
    names = workspace.interface().action_names
    result = {
        "workspace": str(args.workspace),
        "demos": str(args.demos),
        "head": str(args.head),
        "episodes": min(args.episodes, len(demos.episodes)),
        "frames": len(errors["decoded"]),
        "mean_abs_error": {source: round(float(np.mean(e)), 5) for source, e in errors.items()},
        "mean_abs_error_per_action": {source: dict(zip(names, np.round(np.mean(e, axis=0), 4).tolist())) for source, e in errors.items()},
        "pixel_mae_0_255": {camera: round(float(np.mean(e)), 2) for camera, e in pixel_error.items()},
        "command": "python research/probes/teacher_forced.py " + " ".join(sys.argv[1:]),
    }
    if args.results:
        write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
