"""How well can a memoryless MLP imitate the AIRBOT stack_cube expert when it sees the true state?

    python -m benchmarks.privileged_bc --json         # writes benchmarks/results/privileged_bc.json
    python -m benchmarks.privileged_bc --proprio-noise 0 0.05 --eval-episodes 20

An upper bound that separates perception from imitation: the head's input is what a perfect
extractor could give it, the cube's and the cuboid's poses from the simulator (position, and
the sine and cosine of 4x and 2x the yaw, the shapes' symmetries) plus the measured joints and
gripper; its output, training loss, chunk length and execution are the closed-loop MLP recipe's
(16-step chunks of absolute joint targets, Huber loss, temporal ensembling). The object poses
of every demo frame come from replaying the demos in simulation. Each proprio-noise level is
one training run (seed 0) and `--eval-episodes` closed-loop episodes (seeds 100000..).

The default demos are the transfer benchmark's (`benchmarks/transfer.py`: AIRBOT `stack_cube`
easy, `abs_joint`, 100 demos, seeds 0..99); they are collected first if missing.
"""

from __future__ import annotations

import argparse
import json
from collections import deque
from pathlib import Path

import numpy as np
import torch
from torch import nn

from uniact_adapt.sim.task_config import TaskConfig

ROOT = Path(__file__).resolve().parents[1]
CHUNK = 16
EVAL_SEED = TaskConfig.model_fields["seed"].default  # a workspace's first evaluation seed, as `eval` uses it
TRAIN_STEPS, BATCH, LR = 6000, 256, 1e-3


def object_state(env) -> np.ndarray:
    """Cube and cuboid: position and the symmetric yaw features of each."""
    features = []
    for body in (env.episode.cube, env.episode.cuboid):
        position, rotation = env.scene.pose(body)
        yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
        features += [*position, np.sin(4 * yaw), np.cos(4 * yaw), np.sin(2 * yaw), np.cos(2 * yaw)]
    return np.asarray(features)


def privileged_inputs(env, observation) -> np.ndarray:
    """The MLP's input: object state and measured state."""
    return np.concatenate([object_state(env), observation.state])


def replayed_inputs(env, dataset, info) -> tuple[np.ndarray, np.ndarray]:
    """Per demo frame: [object state, measured state] inputs and 16-step chunks of the recorded actions."""
    from uniact_adapt.data.reading import episode_columns

    inputs, chunks = [], []
    for columns, meta in zip(episode_columns(dataset, ["action", "observation.state"]), info.episodes):
        env.reset(meta.seed, np.array(meta.start_joints))
        actions, states = columns["action"], columns["observation.state"]
        for t, action in enumerate(actions):
            inputs.append(np.concatenate([object_state(env), states[t]]))  # privileged_inputs of the replayed frame
            env.step(action)
        chunks.append(clamped_chunks(actions))
    return np.asarray(inputs), np.concatenate(chunks)


def clamped_chunks(actions: np.ndarray) -> np.ndarray:
    """One episode's (T, A) actions → (T, CHUNK, A) chunks of the next CHUNK, the last action repeated past the end."""
    return actions[np.minimum(np.arange(len(actions))[:, None] + np.arange(CHUNK)[None], len(actions) - 1)]


def train_mlp(inputs: np.ndarray, chunks: np.ndarray, proprio_dims: int, proprio_noise: float, seed: int = 0):
    """The closed-loop recipe's MLP on these inputs; returns a function input → (CHUNK, A) actions."""
    from uniact_adapt.data.normalization import PROPRIO_SCALE_FLOOR  # a joint held still in the demos jitters in closed loop

    torch.manual_seed(seed)
    in_mean, in_scale = inputs.mean(0), np.maximum(inputs.std(0), PROPRIO_SCALE_FLOOR)
    out_mean, out_scale = chunks.mean(0), chunks.std(0) + 1e-3
    x = torch.tensor((inputs - in_mean) / in_scale, dtype=torch.float32)
    y = torch.tensor((chunks - out_mean) / out_scale, dtype=torch.float32)
    noise = torch.zeros(inputs.shape[1])
    noise[-proprio_dims:] = torch.tensor(proprio_noise / in_scale[-proprio_dims:], dtype=torch.float32)
    net = nn.Sequential(nn.Linear(x.shape[1], 512), nn.GELU(), nn.Linear(512, 512), nn.GELU(), nn.Linear(512, y[0].numel()))
    optimizer = torch.optim.AdamW(net.parameters(), LR, weight_decay=1e-4)
    for _ in range(TRAIN_STEPS):
        index = torch.randint(len(x), (BATCH,))
        prediction = net(x[index] + torch.randn(BATCH, x.shape[1]) * noise).view(-1, *y.shape[1:])
        loss = nn.functional.huber_loss(prediction, y[index], delta=0.1)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    net.eval()

    @torch.no_grad()
    def predict(row: np.ndarray) -> np.ndarray:
        normalized = torch.tensor((row - in_mean) / in_scale, dtype=torch.float32)[None]
        return net(normalized).view(*y.shape[1:]).numpy() * out_scale + out_mean

    return predict


def closed_loop_success(env, predict, inputs_of, episodes: int, max_steps: int) -> int:
    """Episodes solved with temporal ensembling of the predicted chunks (the policy's weights);
    `inputs_of(env, observation)` is the MLP's input row at each step."""
    from uniact_adapt.heads.config import HeadConfig
    from uniact_adapt.policy import ChunkPrediction, ensembled_action

    successes = 0
    for episode in range(episodes):
        observation, predictions = env.reset(EVAL_SEED + episode), deque(maxlen=CHUNK)
        for step in range(max_steps):
            predictions.append(ChunkPrediction(predict(inputs_of(env, observation)), step))
            result = env.step(ensembled_action(predictions, step, HeadConfig().ensemble_decay))
            observation = result.observation
            if result.success:
                successes += 1
                break
    return successes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=ROOT / "runs" / "bench-transfer" / "demos_100")
    parser.add_argument("--workspace", type=Path, default=ROOT / "runs" / "bench-transfer" / "airbot")
    parser.add_argument("--proprio-noise", type=float, nargs="+", default=[0.0, 0.02, 0.05, 0.1])
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "privileged_bc.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    from benchmarks.benchmark_setup import workspace_at
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.data.recording import open_dataset, read_info
    from uniact_adapt.robot.urdf import quiet_c_output

    torch.set_num_threads(1)
    workspace = workspace_at(args.workspace, "airbot", interface="abs_joint")
    if not (args.dataset / "meta" / "info.json").exists():
        collect(workspace, args.dataset, CollectConfig(episodes=100, variant="easy", workers=2, cameras=workspace.head.cameras))
    info = read_info(args.dataset)
    with quiet_c_output():
        dataset = open_dataset(args.dataset)
    env = workspace.sim_env(info.task, info.variant, cameras=[])
    try:
        inputs, chunks = replayed_inputs(env, dataset, info)
        proprio_dims = dataset.meta.features["observation.state"]["shape"][0]
        success = {}
        for noise in args.proprio_noise:
            solved = closed_loop_success(
                env, train_mlp(inputs, chunks, proprio_dims, noise), privileged_inputs, args.eval_episodes, workspace.task.max_steps
            )
            success[f"proprio_noise={noise:g}"] = solved / args.eval_episodes
            results = {
                "success": success,
                "eval_episodes": args.eval_episodes,
                "demos": len(info.episodes),
                "frames": len(inputs),
                "chunk": CHUNK,
                "train": {"steps": TRAIN_STEPS, "batch": BATCH, "lr": LR, "seed": 0, "hidden": [512, 512]},
                "seeds": {"demos": "0..99", "eval": f"{EVAL_SEED}.."},
                "command": "python -m benchmarks.privileged_bc --json",
            }
            write_text_atomic(args.results, json.dumps(results, indent=2) + "\n")
            if not args.json:
                print(f"proprio noise {noise:g}: {solved}/{args.eval_episodes}", flush=True)
    finally:
        env.close()
    if args.json:
        print(json.dumps(results))


if __name__ == "__main__":
    main()
