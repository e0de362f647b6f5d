"""How well can a memoryless MLP imitate the AIRBOT stack_cube expert when it sees the true state?

    python -m benchmarks.privileged_bc --json         # writes benchmarks/results/privileged_bc.json
    python -m benchmarks.privileged_bc --demos 20 --proprio-noise 0.05 --eval-episodes 20

An upper bound that separates perception from imitation: the head's input is what a perfect
extractor could give it, the cube's and the cuboid's poses from the simulator (position, and
the sine and cosine of 4x and 2x the yaw, the shapes' symmetries) plus the measured joints and
gripper; its output, training loss, chunk length and execution are the closed-loop MLP recipe's
(16-step chunks of absolute joint targets, Huber loss, temporal ensembling). The object poses
of every demo frame come from replaying the demos in simulation. Each proprio-noise level is
one training run (seed 0) and `--eval-episodes` closed-loop episodes (seeds 100000..).

The demos are the transfer benchmark's (`benchmarks/transfer.py`: AIRBOT `stack_cube` easy,
`abs_joint`, `--work`/demos_N for each of `--demos`, seeds 0..N-1, with the workspace's DART
noise); they are collected first if missing. With DART noise the replay executes the perturbed
commands the collection executed (the dataset's `commanded.joints`), so the replayed poses are
the recorded frames'; the training targets stay the expert's recorded actions.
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


def replayed_inputs(env, workspace, root, dataset, info) -> tuple[np.ndarray, np.ndarray, float]:
    """Per demo frame: [object state, measured state] inputs and 16-step chunks of the recorded actions
    (the expert's), the objects' poses from replaying what was executed; and the largest difference
    between a replayed measured arm joint and the recorded one (rad; about 0: the replay is the
    collection. The gripper is left out: its grip on the cube settles a little differently)."""
    from uniact_adapt.data.reading import episode_columns
    from uniact_adapt.data.recording import dataset_kinematics
    from uniact_adapt.replay import EXECUTED_COLUMNS, executed_actions

    interface, kinematics = workspace.interface(), dataset_kinematics(root, info)
    inputs, chunks, joint_error = [], [], 0.0
    for columns, meta in zip(episode_columns(dataset, [*EXECUTED_COLUMNS, "observation.state"]), info.episodes):
        observation = env.reset(meta.seed, np.array(meta.start_joints))
        states, joints = columns["observation.state"], columns["commanded.joints"].shape[1]
        for t, action in enumerate(executed_actions(info, interface, kinematics, columns, meta)):
            joint_error = max(joint_error, float(np.abs(observation.state[:joints] - states[t, :joints]).max()))
            inputs.append(np.concatenate([object_state(env), states[t]]))  # privileged_inputs of the replayed frame
            observation = env.step(action).observation
        chunks.append(clamped_chunks(columns["action"]))
    return np.asarray(inputs), np.concatenate(chunks), joint_error


def clamped_chunks(actions: np.ndarray) -> np.ndarray:
    """One episode's (T, A) actions → (T, CHUNK, A) chunks of the next CHUNK, the last action repeated past the end."""
    return actions[np.minimum(np.arange(len(actions))[:, None] + np.arange(CHUNK)[None], len(actions) - 1)]


def train_mlp(
    inputs: np.ndarray,
    chunks: np.ndarray,
    proprio_dims: int,
    proprio_noise: float,
    seed: int = 0,
    *,
    steps: int = TRAIN_STEPS,
    hidden: int = 512,
    weight_decay: float = 1e-4,
    input_noise: dict[int, float] | None = None,
    relative_joints: int = 0,
    relative_to_noisy: bool = True,
):
    """The closed-loop recipe's MLP on these inputs; returns a function input → (CHUNK, A) actions.
    The keywords are the recipe variants research/probes/privileged_low_data.py screens:
    `input_noise` {input column: std} beside the proprio noise; `relative_joints` J predicts the
    first J action dimensions relative to the first J proprio ones (with `relative_to_noisy`,
    relative to the noisy proprio the MLP sees, else to the recorded one)."""
    from uniact_adapt.data.normalization import PROPRIO_SCALE_FLOOR  # a joint held still in the demos jitters in closed loop

    torch.manual_seed(seed)
    proprio = slice(inputs.shape[1] - proprio_dims, inputs.shape[1])
    joints = slice(proprio.start, proprio.start + relative_joints)
    targets = chunks.copy()
    targets[:, :, :relative_joints] -= inputs[:, None, joints]
    in_mean, in_scale = inputs.mean(0), np.maximum(inputs.std(0), PROPRIO_SCALE_FLOOR)
    out_mean, out_scale = targets.mean(0), targets.std(0) + 1e-3
    x = torch.tensor((inputs - in_mean) / in_scale, dtype=torch.float32)
    y = torch.tensor((targets - out_mean) / out_scale, dtype=torch.float32)
    std = np.zeros(inputs.shape[1])
    std[proprio] = proprio_noise
    for column, value in (input_noise or {}).items():
        std[column] = value
    noise = torch.tensor(std / in_scale, dtype=torch.float32)
    # Normalized target shift per normalized proprio offset, for targets relative to noisy joints.
    joint_gain = torch.tensor(in_scale[joints][None] / out_scale[:, :relative_joints], dtype=torch.float32)
    net = nn.Sequential(nn.Linear(x.shape[1], hidden), nn.GELU(), nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, y[0].numel()))
    optimizer = torch.optim.AdamW(net.parameters(), LR, weight_decay=weight_decay)
    for _ in range(steps):
        index = torch.randint(len(x), (BATCH,))
        offset = torch.randn(BATCH, x.shape[1]) * noise
        target = y[index]
        if relative_joints and relative_to_noisy:
            target = target.clone()
            target[:, :, :relative_joints] -= offset[:, None, joints] * joint_gain
        prediction = net(x[index] + offset).view(-1, *y.shape[1:])
        loss = nn.functional.huber_loss(prediction, target, delta=0.1)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    net.eval()

    @torch.no_grad()
    def predict(row: np.ndarray) -> np.ndarray:
        normalized = torch.tensor((row - in_mean) / in_scale, dtype=torch.float32)[None]
        actions = net(normalized).view(*y.shape[1:]).numpy() * out_scale + out_mean
        actions[:, :relative_joints] += row[joints]
        return actions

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
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-transfer", help="the transfer benchmark's folder")
    parser.add_argument("--demos", type=int, nargs="+", default=[100, 20])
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
    workspace = workspace_at(args.work / "airbot", "airbot", interface="abs_joint")
    results = {
        "success": {},
        "eval_episodes": args.eval_episodes,
        "demos_dart_noise": {},
        "frames": {},
        "replay_joint_error": {},
        "chunk": CHUNK,
        "train": {"steps": TRAIN_STEPS, "batch": BATCH, "lr": LR, "seed": 0, "hidden": [512, 512]},
        "seeds": {"demos": "0..N-1", "eval": f"{EVAL_SEED}.."},
        "command": "python -m benchmarks.privileged_bc --json",
    }
    for count in args.demos:
        demos = args.work / f"demos_{count}"
        if not (demos / "meta" / "info.json").exists():
            collect(workspace, demos, CollectConfig(episodes=count, variant="easy", workers=2, cameras=workspace.head.cameras))
        info = read_info(demos)
        results["demos_dart_noise"][f"demos={count}"] = info.dart_noise  # what the demos were collected with
        with quiet_c_output():
            dataset = open_dataset(demos)
        env = workspace.sim_env(info.task, info.variant, cameras=[])
        try:
            inputs, chunks, joint_error = replayed_inputs(env, workspace, demos, dataset, info)
            results["replay_joint_error"][f"demos={count}"] = round(joint_error, 6)
            proprio_dims = dataset.meta.features["observation.state"]["shape"][0]
            results["frames"][f"demos={count}"] = len(inputs)
            success = results["success"].setdefault(f"demos={count}", {})
            for noise in args.proprio_noise:
                predict = train_mlp(inputs, chunks, proprio_dims, noise)
                solved = closed_loop_success(env, predict, privileged_inputs, args.eval_episodes, workspace.task.max_steps)
                success[f"proprio_noise={noise:g}"] = solved / args.eval_episodes
                write_text_atomic(args.results, json.dumps(results, indent=2) + "\n")
                if not args.json:
                    print(f"{count} demos, proprio noise {noise:g}: {solved}/{args.eval_episodes}", flush=True)
        finally:
            env.close()
    if args.json:
        print(json.dumps(results))


if __name__ == "__main__":
    main()
