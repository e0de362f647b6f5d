"""The deployable policy: camera images + instruction (+ proprio) → one action of the robot's interface.

    from uniact_adapt import Policy
    policy = Policy.load("airbot", "airbot/heads")          # workspace, head checkpoint
    policy.reset()                                          # at the start of every episode
    action = policy.act({"images": {"primary": rgb}, "proprio": q_and_gripper,
                         "instruction": "stack the small cube on the cuboid"})

`act` runs extractor → u* → vision backbone → head → de-normalization, and returns the action in
the workspace interface's layout (`policy.action_names`). Turn it into a joint command with
`uniact_adapt.interfaces.InterfaceExecutor`, which applies the safety envelope of `robot.yaml`;
on a real robot, send that command to your joint position controller. A raw head's action is the
dataset's own vector: `policy.interface.safe_action(action)` applies its envelope (finite, within
the bounds measured on the training actions).

Execution modes: `replan` (as the official code: predict a chunk every step, execute its first
action), `open_loop` (execute `open_loop_steps` actions of a chunk before predicting again),
`ensemble` (ACT temporal ensembling: average every chunk's prediction for the current step with
exponential weights, oldest first). The default is head.yaml's `execution`; unset, ensemble for
ACT heads and replan for MLP heads.

Non-finite values: an observation whose proprio or camera image holds NaN or infinity is refused
with NonFiniteObservationError before anything runs. A predicted chunk with a non-finite value is
logged (once per episode) and never kept for later steps, where it would poison ensembling and
open-loop execution; `act` then returns what the kept predictions give for this step (ensemble),
else an all-NaN action, which `InterfaceExecutor` refuses, holding the last safe command (or
raising NonFiniteActionError in strict mode). The policy invents no action of its own: repeating
the previous one would keep moving under a relative interface.
"""

from __future__ import annotations

import copy
import logging
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import get_args

import numpy as np
import torch

from uniact_adapt.data.normalization import Normalizer
from uniact_adapt.errors import NonFiniteObservationError, UniactError
from uniact_adapt.extractors.lora import ExtractorLora
from uniact_adapt.extractors.registry import load_extractor
from uniact_adapt.extractors.weights import load_strict
from uniact_adapt.heads.checkpoint import HeadMetadata, list_heads, load_extractor_lora_state, load_head
from uniact_adapt.heads.config import ExecutionMode
from uniact_adapt.heads.inputs import normalized_proprio, observation_features
from uniact_adapt.interfaces import RAW_INTERFACE, RawInterface, RobotInterface
from uniact_adapt.workspace import Workspace, load_workspace

EXECUTION_MODES = get_args(ExecutionMode)
logger = logging.getLogger(__name__)


@dataclass
class ChunkPrediction:
    actions: np.ndarray  # (chunk, A), de-normalized
    made_at: int  # control step of the prediction


def ensembled_action(predictions, step: int, decay: float) -> np.ndarray | None:
    """ACT temporal ensembling: every prediction's action for `step` (oldest first; those whose
    chunk has passed `step` are skipped), averaged with weights exp(-decay * i); None when no
    prediction covers `step`."""
    current = [p.actions[step - p.made_at] for p in predictions if step - p.made_at < len(p.actions)]
    if not current:
        return None
    return np.average(np.stack(current), axis=0, weights=np.exp(-decay * np.arange(len(current))))


def resolve_head(path: Path, name: str | None, workspace: Workspace) -> tuple[Path, str]:
    """A head checkpoint folder (or one head's file) and the head to use from it."""
    path = Path(path)
    if path.is_file():
        return path.parent, path.stem
    available = list_heads(path)
    if name is not None or len(available) <= 1:
        return path, name or (available[0] if available else f"{workspace.robot.name}_{workspace.robot.interface}")
    preferred = f"{workspace.robot.name}_{workspace.robot.interface}"
    if preferred in available:
        return path, preferred
    raise UniactError(f"{path} holds several heads ({', '.join(available)}); choose one with --head-name")


def head_interface(workspace: Workspace, metadata: HeadMetadata) -> RobotInterface | RawInterface:
    """The interface a head's actions are in: the workspace's, checked against the head's action
    names; for a raw head, the one its checkpoint defines (names and bounds from its dataset)."""
    if metadata.robot != workspace.robot.name or metadata.interface != workspace.robot.interface:
        raise UniactError(
            f"head was trained for robot {metadata.robot!r} with interface {metadata.interface!r}, but the workspace is "
            f"robot {workspace.robot.name!r} with interface {workspace.robot.interface!r}"
        )
    if metadata.interface == RAW_INTERFACE:
        return RawInterface(metadata.action_names, metadata.action_bounds)
    interface = workspace.interface(metadata.interface)
    if metadata.action_names != interface.action_names:
        raise UniactError(f"head action names {metadata.action_names} differ from interface {interface.name}: {interface.action_names}")
    return interface


class Policy:
    def __init__(
        self,
        workspace: Workspace,
        head,
        metadata,
        extractor,
        execution: ExecutionMode = "replan",
        open_loop_steps: int | None = None,
        device: str = "cpu",
        ensemble_decay: float | None = None,
        *,
        head_name: str | None = None,
        head_folder: Path | None = None,
    ):
        """`head_name`, `head_folder`: where the head was loaded from (`load` sets them; they name
        evaluation results)."""
        if execution not in EXECUTION_MODES:
            raise UniactError(f"unknown execution mode {execution!r}; valid: {', '.join(EXECUTION_MODES)}")
        self.interface = head_interface(workspace, metadata)
        self.workspace = workspace
        self.head_name, self.head_folder = head_name, head_folder
        self.head = head.to(device).eval()
        self.metadata = metadata
        self.extractor = extractor.to(device).eval()
        self.normalizer = Normalizer(metadata.normalization)
        self.execution = execution
        if open_loop_steps is not None and open_loop_steps < 1:
            raise UniactError(f"open-loop steps must be at least 1, got {open_loop_steps}")
        if ensemble_decay is not None and ensemble_decay < 0:
            raise UniactError(f"ensemble decay must be >= 0, got {ensemble_decay}")
        self.ensemble_decay = metadata.head.ensemble_decay if ensemble_decay is None else ensemble_decay
        self.chunk_length = metadata.chunk_length
        self.open_loop_steps = min(open_loop_steps or self.chunk_length, self.chunk_length)
        self.action_names = metadata.action_names
        self.device = torch.device(device)
        self.vision_backbone = self.extractor.vision_backbone  # replaced by a head's fine-tuned copy
        self.latencies_ms: list[float] = []
        self.reset()

    @classmethod
    def load(
        cls,
        workspace: Path | Workspace,
        head: Path,
        *,
        head_name: str | None = None,
        extractor: str | None = None,
        checkpoint: Path | None = None,
        processor: Path | None = None,
        execution: ExecutionMode | None = None,
        open_loop_steps: int | None = None,
        device: str = "cpu",
        ensemble_decay: float | None = None,
    ) -> Policy:
        """Load a head and the extractor it was trained on (checked by weights hash)."""
        workspace = workspace if isinstance(workspace, Workspace) else load_workspace(Path(workspace))
        folder, name = resolve_head(head, head_name, workspace)
        loaded = load_head(folder, name, device)
        wanted = loaded.metadata.extractor
        model = load_extractor(extractor or wanted.name, checkpoint, processor, device)
        identity = model.identity()
        if identity != wanted:
            raise UniactError(
                f"head {name!r} was trained on extractor {wanted.name} ({wanted.weights_sha256[:12]}), "
                f"but {identity.name} ({identity.weights_sha256[:12]}) is loaded; retrain the head or load that extractor"
            )
        if loaded.metadata.extractor_lora is not None:  # trained with --extractor-lora: adapt this fresh extractor alike
            adapters = ExtractorLora(model, loaded.metadata.extractor_lora)
            load_strict(adapters, load_extractor_lora_state(folder, name, device), f"{folder / name}.safetensors")
        if execution is None:
            execution = loaded.metadata.head.default_execution
        policy = cls(
            workspace,
            loaded.head,
            loaded.metadata,
            model,
            execution,
            open_loop_steps,
            device,
            ensemble_decay,
            head_name=name,
            head_folder=folder,
        )
        if loaded.vision_backbone_state is not None:  # trained with --train-vision-backbone
            backbone = copy.deepcopy(model.vision_backbone)
            load_strict(backbone, loaded.vision_backbone_state, f"{folder / name}.safetensors")
            policy.vision_backbone = backbone.eval()
        return policy

    @property
    def execution_settings(self) -> dict:
        """How the chunks are executed, with the setting that mode reads (for result files)."""
        detail = {"open_loop": {"open_loop_steps": self.open_loop_steps}, "ensemble": {"ensemble_decay": self.ensemble_decay}}
        return {"execution": self.execution, **detail.get(self.execution, {})}

    def reset(self) -> None:
        """Forget the predictions of the previous episode."""
        self._step = 0
        self._predictions: deque[ChunkPrediction] = deque(maxlen=self.chunk_length)
        self._warned_non_finite = False

    def check_observation(self, observation: dict) -> None:
        """Refuse an observation without a camera the head reads, with proprio of another size, or
        with a non-finite proprio or image value (NonFiniteObservationError)."""
        missing = [c for c in self.metadata.head.cameras if c not in observation["images"]]
        if missing:
            raise UniactError(f"observation has no image from camera(s) {', '.join(missing)}")
        for camera in self.metadata.head.cameras:
            image = np.asarray(observation["images"][camera])
            # Integer images are finite by construction: skip the per-pixel pass.
            if not np.issubdtype(image.dtype, np.integer) and not np.isfinite(image).all():
                raise NonFiniteObservationError(f"image from camera {camera!r} has non-finite pixel values")
        if self.metadata.inputs.proprio_dim:
            proprio = np.asarray(observation["proprio"], dtype=np.float64)
            if proprio.shape != (self.metadata.inputs.proprio_dim,):
                raise UniactError(f"proprio has shape {proprio.shape}, the head expects ({self.metadata.inputs.proprio_dim},)")
            bad = np.flatnonzero(~np.isfinite(proprio))
            if bad.size:
                raise NonFiniteObservationError(f"proprio is not finite at index {', '.join(map(str, bad))} ({proprio[bad].tolist()})")

    @torch.no_grad()
    def predict_chunk(self, observation: dict, code: int | None = None) -> np.ndarray:
        """(chunk, A) de-normalized actions for this observation, as the head predicted them: a
        non-finite value is logged (once per episode), and `act` never executes it. `code`: decode
        this universal action instead of the one the extractor picks (`uniact-adapt play`)."""
        self.check_observation(observation)
        # (H, W, 3) camera images → a batch of one (1, 3, H, W) image each.
        images = {
            camera: torch.as_tensor(np.ascontiguousarray(observation["images"][camera])).permute(2, 0, 1)[None].to(self.device)
            for camera in self.metadata.head.cameras
        }
        features = observation_features(
            self.extractor,
            self.metadata.head,
            images,
            [observation["instruction"]],
            vision_backbone=self.vision_backbone,
            universal_action=self.metadata.universal_action,
            chosen_codes=None if code is None else torch.tensor([code]),
        )
        proprio = None
        if self.metadata.inputs.proprio_dim:
            proprio = normalized_proprio(self.normalizer, observation["proprio"], self.device)[None]
        output = self.head(features.tokens.float(), features.u.float(), proprio)
        actions = self.normalizer.denormalize_actions(output.actions[0].double().cpu().numpy())
        if not np.isfinite(actions).all() and not self._warned_non_finite:
            logger.warning(
                "the head predicted non-finite actions at step %d; they are not executed (later ones of this episode are not logged)",
                self._step,
            )
            self._warned_non_finite = True
        return actions

    def _finite_prediction(self, observation: dict, code: int | None) -> ChunkPrediction | None:
        """This step's chunk, or None when it holds a non-finite value (never kept)."""
        actions = self.predict_chunk(observation, code)
        return ChunkPrediction(actions, self._step) if np.isfinite(actions).all() else None

    def act(self, observation: dict, code: int | None = None) -> np.ndarray:
        """The action to execute now, per the execution mode; all NaN when the head predicted a
        non-finite one (see the module docstring: the safety envelope then holds). `code`: as in
        predict_chunk."""
        started = time.perf_counter()
        self.check_observation(observation)  # every step: an open-loop step predicts nothing
        step = self._step
        action = None
        if self.execution == "replan":
            prediction = self._finite_prediction(observation, code)
            action = None if prediction is None else prediction.actions[0]
        elif self.execution == "open_loop":
            if not self._predictions or step - self._predictions[-1].made_at >= self.open_loop_steps:
                prediction = self._finite_prediction(observation, code)
                if prediction is not None:
                    self._predictions.append(prediction)
            latest = self._predictions[-1] if self._predictions else None
            if latest is not None and step - latest.made_at < self.open_loop_steps:
                action = latest.actions[step - latest.made_at]
        else:
            prediction = self._finite_prediction(observation, code)
            if prediction is not None:
                self._predictions.append(prediction)
            action = ensembled_action(self._predictions, step, self.ensemble_decay)
        if action is None:
            action = np.full(len(self.action_names), np.nan)
        self._step += 1
        self.latencies_ms.append((time.perf_counter() - started) * 1000)
        return action
