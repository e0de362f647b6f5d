"""The `uniact` policy type's config: what LeRobot reads from an exported folder's config.json.

The head, its workspace (robot spec, URDF, head and feature configs) and the extractor's identity
live beside it in the folder; the config names them and carries LeRobot's feature shapes.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig
from lerobot.optim.optimizers import AdamWConfig


@PreTrainedConfig.register_subclass("uniact")
@dataclass
class UniactConfig(PreTrainedConfig):
    # The head in the folder's heads/ and the extractor it was trained on (by name and weights hash).
    head_name: str = ""
    extractor: str = "uniact-mini"
    extractor_weights_sha256: str = ""
    # A local checkpoint for extractors that do not ship with uniact-adapt (uniact-0.5b: basemodel.pt).
    extractor_checkpoint: str | None = None
    extractor_processor: str | None = None
    # The instruction used when a batch carries no `task` (LeRobot passes the dataset's task).
    instruction: str = ""
    # The workspace's execution mode and chunk length, for reference: the policy executes as the head's
    # own settings say (`replan`, `open_loop` or `ensemble`).
    execution: str = "replan"
    chunk_size: int = 1
    # When features.yaml maps the robot's state (`state_dimensions`): the names, in order, of the
    # `observation.state` the policy reads and of the `action` it returns, in the robot's own units
    # (those of the training dataset); check them against the robot's observation_features. None:
    # our layout (arm joints in rad, then gripper openings).
    state_names: list[str] | None = None

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.chunk_size))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        # Heads train with `uniact-adapt train` (frozen extractor, cached features), not with lerobot-train.
        return AdamWConfig(lr=3e-4)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if not self.head_name:
            raise ValueError("a uniact policy config names its head (head_name); write the folder with `uniact-adapt export`")
