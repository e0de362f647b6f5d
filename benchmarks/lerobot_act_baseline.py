"""Peer baseline for benchmarks/adaptation.py: LeRobot's own ACTPolicy, trained from scratch.

LeRobot's defaults (ResNet18 + transformer, chunk 100, n_action_steps 100), except
`pretrained_backbone_weights=None` (no ImageNet download offline), trained on the same demos for
a fixed wall-clock budget, then run in our closed-loop evaluation through a small adapter with
the Policy interface `evaluate()` uses.
"""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

from uniact_adapt.heads.config import HeadConfig


def train_act(dataset: Path, seconds: float, seed: int = 0, batch_size: int = 8):
    """Train ACTPolicy on `dataset` for `seconds` of wall time; returns (policy, pre, post, steps)."""
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.datasets.utils import dataset_to_policy_features
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.act.processor_act import make_act_pre_post_processors

    torch.manual_seed(seed)
    repo_id = f"local/{Path(dataset).name}"
    meta = LeRobotDatasetMetadata(repo_id, root=dataset)
    features = dataset_to_policy_features(meta.features)
    inputs = {k: f for k, f in features.items() if k in ("observation.images.primary", "observation.state")}
    outputs = {k: f for k, f in features.items() if f.type is FeatureType.ACTION and k == "action"}
    config = ACTConfig(input_features=inputs, output_features=outputs, pretrained_backbone_weights=None, device="cpu")
    data = LeRobotDataset(
        repo_id, root=dataset, video_backend="pyav", delta_timestamps={"action": [i / meta.fps for i in range(config.chunk_size)]}
    )
    policy = ACTPolicy(config).train()
    pre, post = make_act_pre_post_processors(config, meta.stats)
    preset = config.get_optimizer_preset()  # what lerobot-train would use
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=preset.lr, weight_decay=preset.weight_decay)
    loader = torch.utils.data.DataLoader(data, batch_size=batch_size, shuffle=True, num_workers=0, drop_last=True)
    steps, started = 0, time.perf_counter()
    while time.perf_counter() - started < seconds:
        for batch in loader:
            loss, _ = policy.forward(pre(batch))
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), preset.grad_clip_norm)
            optimizer.step()
            steps += 1
            if time.perf_counter() - started >= seconds:
                break
    return policy.eval(), pre, post, steps


class ACTAdapter:
    """Makes a LeRobot ACTPolicy look like uniact_adapt.Policy to `evaluate()`."""

    execution = "lerobot-act"
    # What evaluate() records of how chunks are executed: LeRobot's ACT runs its own queue.
    execution_settings = {"execution": "lerobot-act"}

    def __init__(self, workspace, policy, pre, post):
        self.workspace = workspace
        self.metadata = SimpleNamespace(head=HeadConfig(extractor_camera="primary", backbone_cameras=["primary"]))  # the cameras it renders
        self.policy, self.pre, self.post = policy, pre, post
        self.latencies_ms: list[float] = []

    def reset(self) -> None:
        self.policy.reset()

    @torch.no_grad()
    def act(self, observation: dict) -> np.ndarray:
        started = time.perf_counter()
        image = torch.as_tensor(observation["images"]["primary"]).permute(2, 0, 1).float() / 255.0
        batch = {
            "observation.images.primary": image,
            "observation.state": torch.as_tensor(observation["proprio"], dtype=torch.float32),
            "task": observation["instruction"],
        }
        action = self.post(self.policy.select_action(self.pre(batch)))
        self.latencies_ms.append((time.perf_counter() - started) * 1000)
        return action[0].double().numpy()
