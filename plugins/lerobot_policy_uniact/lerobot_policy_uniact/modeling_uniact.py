"""The `uniact` policy: uniact-adapt's `Policy` (frozen extractor → u*, vision features, head, the
head's execution mode) followed by the workspace's interface and safety envelope, so what LeRobot
sends to the robot is a joint command: arm joint positions (rad) then one gripper opening per arm
(0 closed, 1 open), the layout of the workspace's proprio. Where features.yaml maps the training
dataset's state onto ours (`state_dimensions`, or `gripper_range` alone), the policy reads
`observation.state` and writes the command in the dataset's names, order and units instead (the
robot's: a LeRobot follower's `shoulder_pan.pos` in degrees, its gripper 0 to 100), converted by
uniact_adapt.data.features; the envelope applies in our units, before the command is converted.

Every action passes the envelope of robot.yaml (joint limits, per-step limit); a non-finite
prediction is refused and the last safe command held, as in `uniact-adapt eval`. A raw head
(`interface: raw`) returns the dataset's own action vector through its envelope: clipped to the
bounds its checkpoint stores, and a non-finite prediction raises NonFiniteActionError (the policy
cannot know which command is safe to hold).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_policy_uniact.configuration_uniact import UniactConfig
from uniact_adapt.errors import UniactError
from uniact_adapt.interfaces import InterfaceExecutor, RawInterface
from uniact_adapt.policy import Policy
from uniact_adapt.workspace import FEATURES_FILE

# An exported folder: config.json and the processors' JSON for LeRobot, and these two for us.
WORKSPACE_DIR, HEADS_DIR = "workspace", "heads"


def _image_bytes(image: torch.Tensor) -> np.ndarray:
    """A LeRobot camera frame, float (3, H, W) in [0, 1], as the (H, W, 3) uint8 image it was made from."""
    return (image.detach().float().cpu().clamp(0, 1) * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()


class UniactPolicy(PreTrainedPolicy):
    config_class = UniactConfig
    name = "uniact"

    def __init__(self, config: UniactConfig, folder: str | Path | None = None, **kwargs):
        super().__init__(config)
        if folder is None:
            raise ValueError(
                "a uniact policy is loaded from a folder written by `uniact-adapt export` (--policy.path=FOLDER); "
                "its heads train with `uniact-adapt train`, not lerobot-train"
            )
        self.folder = Path(folder)
        self.policy = Policy.load(
            self.folder / WORKSPACE_DIR,
            self.folder / HEADS_DIR,
            head_name=config.head_name,
            extractor=config.extractor,
            checkpoint=config.extractor_checkpoint,
            processor=config.extractor_processor,
            device=config.device or "cpu",
        )
        self.head = self.policy.head  # a submodule, so LeRobot's .to() and .eval() reach it
        workspace = self.policy.workspace
        self.interface = self.policy.interface
        self.kinematics = None if workspace.raw else workspace.kinematics()
        self.camera_keys = {camera: workspace.features.cameras[camera] for camera in self.policy.metadata.head.cameras}
        self.state_key = workspace.features.state
        # The robot's state and command as the training dataset recorded them: its names (None: ours) and units.
        self.features = workspace.features
        self.state_names = self.policy.metadata.recorded_state_names  # None for a raw head, whose state is as recorded
        problem = self.features.state_write_back_problem(self.state_names)
        if problem is not None:
            raise UniactError(f"{self.folder / WORKSPACE_DIR / FEATURES_FILE}: {problem}")
        if config.state_names != self.state_names:
            raise ValueError(f"config.json's state_names {config.state_names} differ from the head's recorded state {self.state_names}")
        self.executor: InterfaceExecutor | None = None

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path: str | Path, *, config: PreTrainedConfig | None = None, **kwargs) -> UniactPolicy:
        folder = Path(pretrained_name_or_path)
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder}: not a folder; a uniact policy loads from the local folder `uniact-adapt export` wrote")
        config = config or PreTrainedConfig.from_pretrained(folder)
        return cls(config, folder=folder).eval()

    def _save_pretrained(self, save_directory: Path) -> None:
        import shutil

        self.config._save_pretrained(save_directory)
        for name in (WORKSPACE_DIR, HEADS_DIR):
            if Path(save_directory).resolve() != self.folder.resolve():
                shutil.copytree(self.folder / name, Path(save_directory) / name, dirs_exist_ok=True)

    def reset(self) -> None:
        """At the start of every episode: forget the chunks, and take the next state as the command in force."""
        self.policy.reset()
        self.executor = None

    def _observation(self, batch: dict) -> dict:
        # Only a raw head without proprio reads no state (no executor starts from it either).
        state = batch[self.state_key] if self.state_key in self.config.input_features else None
        if state is not None and (state.ndim != 2 or state.shape[0] != 1):
            raise ValueError(f"a uniact policy acts on one observation at a time; {self.state_key} has shape {tuple(state.shape)}")
        if state is not None and self.state_names is not None and state.shape[1] != len(self.state_names):
            raise ValueError(f"{self.state_key} has {state.shape[1]} values; the policy reads {len(self.state_names)}: {self.state_names}")
        proprio = None
        if state is not None:  # a raw head's state converts to itself: no mapping, no gripper columns
            proprio = self.features.state_as_ours(
                state[0].detach().double().cpu().numpy(), self.state_names, self.interface.proprio_gripper_columns
            )
        task = batch.get("task") or self.config.instruction
        return {
            "images": {camera: _image_bytes(batch[key][0]) for camera, key in self.camera_keys.items()},
            "proprio": proprio,
            "instruction": task[0] if isinstance(task, list | tuple) else task,
        }

    @torch.no_grad()
    def select_action(self, batch: dict, **kwargs) -> torch.Tensor:
        """(1, joints + grippers): the joint command for this step, after the safety envelope, in
        the recorded state's names and units where features.yaml maps them; a raw head's (1, A)
        action, after its envelope."""
        observation = self._observation(batch)
        if isinstance(self.interface, RawInterface):
            return torch.as_tensor(self.interface.safe_action(self.policy.act(observation)), dtype=torch.float32)[None]
        if self.executor is None:
            dof = sum(arm.dof for arm in self.interface.spec.arms)
            self.executor = InterfaceExecutor(
                self.interface, self.kinematics, observation["proprio"][:dof], gripper_start=observation["proprio"][dof:]
            )
        command = self.executor.step(self.policy.act(observation))
        command_ours = np.concatenate([command.q, command.gripper])
        recorded = self.features.state_as_recorded(command_ours, self.state_names, self.interface.proprio_gripper_columns)
        return torch.as_tensor(recorded, dtype=torch.float32)[None]

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict, **kwargs) -> torch.Tensor:
        """(1, chunk, A): the head's chunk for this observation in the workspace interface's actions,
        in our units whatever features.yaml maps (not joint commands: a relative chunk is a joint
        command only once executed in order)."""
        return torch.as_tensor(self.policy.predict_chunk(self._observation(batch)), dtype=torch.float32)[None]

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict | None]:
        raise NotImplementedError("uniact heads train with `uniact-adapt train` on the frozen extractor, not through LeRobot")

    def get_optim_params(self) -> dict:
        return {"params": list(self.head.parameters())}
