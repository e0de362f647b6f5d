"""Head training on a frozen extractor: `uniact-adapt train`.

The extractor, codebook and vision backbone stay frozen (hard codes), so a head's inputs are
computed once into the feature cache and training only runs the head; `--train-vision-backbone`
(a backbone copy) and `--extractor-lora` (adapters on the extractor) train with it and compute
their part of the inputs every step. `accelerate` runs the same code on a CPU, one GPU (bf16) or
several processes (`accelerate launch`): every process draws the same global batch from one seeded
generator and takes its own slice, so N processes compute exactly the gradient of one process
with the whole batch.
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pydantic
import torch
from torch import nn

from uniact_adapt.config import parse_model, write_text_atomic
from uniact_adapt.data.normalization import ModeField, Normalizer, fit_normalization, normalized_proprio_noise
from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.lora import ExtractorLora, lora_spec
from uniact_adapt.heads.checkpoint import METADATA_SUFFIX, WEIGHTS_SUFFIX, HeadMetadata, build_head, save_head
from uniact_adapt.heads.config import HeadConfig
from uniact_adapt.heads.inputs import normalized_proprio
from uniact_adapt.heads.loss import head_loss
from uniact_adapt.interfaces import RawInterface
from uniact_adapt.locking import exclusive
from uniact_adapt.training import feature_cache
from uniact_adapt.training.augment import CROP_AREA, CROP_ASPECT, CropSettings, augment_views
from uniact_adapt.training.curves import read_curves, write_curves
from uniact_adapt.training.demos import Demos, action_chunks, load_views, open_demos, split_episodes
from uniact_adapt.training.loop import StepCadence, run_steps
from uniact_adapt.training.optimizer import OptimizerSettings
from uniact_adapt.training.state import load_state_meta, restore_state, save_state
from uniact_adapt.workspace import HEAD_FILE, Workspace

TRAIN_STATE_DIR = ".train_state"
RECORD_SUFFIX = ".train.json"
CURVES_SUFFIX = ".curves"  # <head>.curves.csv and <head>.curves.png: each head of a folder its own


class NonFiniteLoss(UniactError):
    """Training met a NaN or infinite loss or gradient; the weights were not updated by it."""


# A backbone step costs about 14x a cached-feature step on 2 cores, so fewer, smaller batches, and
# crops that keep most of the image. On AIRBOT stack_cube, 200 demos: 86% easy, 72% hard (4000
# steps: 94% and 90%, about twice the time; research/log.md, issue 40).
TRAINED_BACKBONE_MLP = {"steps": 2_000, "batch_size": 32, "crop_area": (0.8, 1.0)}


class TrainConfig(OptimizerSettings, CropSettings):
    """Head training settings. MLP defaults are the paper's fast-adaptation recipe; the crops are
    those of the trained backbone (`--train-vision-backbone`)."""

    steps: pydantic.PositiveInt = 10_000
    batch_size: pydantic.PositiveInt = 128
    lr: pydantic.PositiveFloat = 3e-4
    normalization: ModeField = "mean_std"
    checkpoint_every: pydantic.PositiveInt = 1000
    validate_every: pydantic.PositiveInt = 500
    validation_fraction: float = pydantic.Field(0.1, ge=0.0, lt=1.0)
    seed: int = 0
    # The official recipe: a copy of the vision backbone trains with the head, on augmented
    # images; only u* is cached. Default: the backbone stays frozen and its features are cached.
    train_vision_backbone: bool = False
    # An ablation (`--no-universal-action`): the head sees zeros in place of u*, which measures
    # what the universal action adds over the vision features alone.
    universal_action: bool = True
    # `--universal-action-dropout P`: each training sample's u* is replaced by the zeros of
    # --no-universal-action with probability P, so the head cannot lean on u* where vision and
    # proprio say the same (on stack_cube the frozen heads without u* scored 6-20 points higher in
    # every pair measured).
    # Left out of dumps when 0, so the records of runs made before it (benchmark keys, saved
    # training states) still match.
    universal_action_dropout: float = pydantic.Field(0.0, ge=0.0, le=1.0, exclude_if=lambda p: p == 0.0)
    # `--extractor-lora R`: PEFT LoRA adapters of rank R on the extractor's feature network train
    # with the head, so u* is recomputed every step (never cached). The codebook stays frozen.
    extractor_lora_rank: pydantic.PositiveInt | None = None
    # Std (rad or m, per proprio dimension) of Gaussian noise added to the proprio of every training
    # batch (heads that read proprio). Without it a head learns to trust proprio exactly, and in
    # closed loop its own small errors feed back through proprio and run away: on AIRBOT
    # stack_cube 0.05 measured best of 0 / 0.02 / 0.05 / 0.1 (research/log.md, head recipe screens).
    proprio_noise: float = pydantic.Field(0.05, ge=0.0)
    # `--feature-crops K`: with the backbone and extractor frozen, the feature cache holds each frame
    # and K crops of it (the crops above, colour jitter), and every training sample reads one of the
    # K + 1 at random: augmentation for a head on cached features. 0: the frames only.
    feature_crops: int = pydantic.Field(0, ge=0)

    @pydantic.model_validator(mode="after")
    def _compatible_options(self) -> TrainConfig:
        if self.extractor_lora_rank is not None and not self.universal_action:
            raise ValueError("--extractor-lora adapts u*, which --no-universal-action replaces by zeros; choose one")
        if self.universal_action_dropout and (not self.universal_action or self.extractor_lora_rank is not None):
            raise ValueError(
                "--universal-action-dropout zeroes cached u* of some samples; with --no-universal-action there is none, "
                "and --extractor-lora computes u* every step; choose one"
            )
        if self.feature_crops and (self.train_vision_backbone or self.extractor_lora_rank is not None):
            raise ValueError(
                "--feature-crops augments cached features; with --train-vision-backbone or --extractor-lora "
                "nothing is cached (the backbone's images are augmented anyway); choose one"
            )
        return self

    def crops(self) -> feature_cache.FeatureCrops | None:
        """The cache's augmented copies, or None without --feature-crops."""
        if not self.feature_crops:
            return None
        return feature_cache.FeatureCrops(self.feature_crops, self.crop_area, self.crop_aspect, self.seed)

    def resume_relevant(self) -> dict:
        """The settings a resumed run must share with the saved one (the length and the logging
        intervals may change: extending a finished run is a resume too)."""
        return self.model_dump(mode="json", exclude={"steps", "checkpoint_every", "validate_every"})

    def recipe(self) -> dict:
        """What tells the default recipes apart (backbone, budget, crops), as results files record it."""
        return self.model_dump(mode="json", include={"train_vision_backbone", "steps", "batch_size", "crop_area"})

    @classmethod
    def defaults_for(cls, head: HeadConfig, **overrides) -> TrainConfig:
        """The recipe for this head.yaml, with the options given (None: not given). The backbone trains
        when `train_vision_backbone` says so, else as head.yaml's `vision_backbone` says; asking for
        `feature_crops`, which augment cached features, implies the frozen one. ACT: sized for
        head.yaml's CPU size (`new-robot --act-size cpu`, 2.8M parameters), which trains in well under
        an hour on 2 CPU cores (docs/results.md#act-training-step); the paper size (21M) on a GPU may
        want more steps and a smaller lr (--steps, --lr)."""
        given = {k: v for k, v in overrides.items() if v is not None}
        given.setdefault("train_vision_backbone", head.vision_backbone == "trained" and not given.get("feature_crops"))
        if head.type == "act":
            base = {"batch_size": 64, "lr": 3e-4, "steps": 5_000}
        else:
            base = TRAINED_BACKBONE_MLP if given["train_vision_backbone"] else {}
        return parse_model(cls, {**base, **given}, "train options")


@dataclass(frozen=True)
class TrainResult:
    head_folder: str
    head_name: str
    steps: int
    steps_run: int  # by the call that wrote this: fewer than steps where it resumed a checkpoint
    train_seconds: float
    cache_seconds: float
    cache_hit: bool
    frames: int
    episodes: int
    train_loss: float
    validation_loss: float | None
    floored_dimensions: list[str]

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def recorded(cls, path: Path) -> TrainResult | None:
        """The record a training wrote, or None where there is none or it predates one of the fields."""
        try:
            return cls(**json.loads(path.read_text()))
        except (FileNotFoundError, json.JSONDecodeError, TypeError):
            return None


@dataclass(frozen=True)
class TrainingTensors:
    vision: torch.Tensor  # cached features (N, V, n, 512), or uint8 views (N, V, 3, H, W) when the backbone trains
    u: torch.Tensor | None  # cached u* (N, 128); None when the extractor trains (extractor LoRA)
    # With --feature-crops, vision and u have a copy axis after N (copy 0: the frame itself).
    proprio: torch.Tensor | None
    targets: torch.Tensor  # (N, chunk, A) normalized
    past_end: torch.Tensor  # (N, chunk) bool
    # With extractor LoRA, what u* is computed from: uint8 primary-camera images (N, 3, H, W) and instructions.
    primary: torch.Tensor | None = None
    instructions: list[str] | None = None
    feature_copies: bool = False


class TrainedModel(nn.Module):
    """What the optimizer updates: the head and, with train_vision_backbone, its own backbone copy;
    with extractor LoRA, the adapters on a copy of the extractor."""

    def __init__(self, head: nn.Module, vision_backbone: nn.Module | None, extractor_lora: ExtractorLora | None = None):
        super().__init__()
        self.head = head
        self.vision_backbone = vision_backbone
        self.extractor_lora = extractor_lora

    def forward(self, vision, u, proprio, targets, past_end):
        """`u`: u* (B, 128), or with extractor LoRA the (images, instructions) it is computed from."""
        if self.extractor_lora is not None:
            u = self.extractor_lora(*u)
        if self.vision_backbone is not None:
            vision = self.vision_backbone(vision).tokens
        return self.head(vision.float(), u, proprio, targets, past_end)


def _frames_of(demos: Demos, episodes: np.ndarray) -> np.ndarray:
    return np.concatenate([demos.episodes[e] for e in episodes]) if len(episodes) else np.zeros(0, dtype=np.int64)


def build_features(
    extractor,
    identity,
    demos: Demos,
    workspace: Workspace,
    mode: str,
    accelerator,
    rebuild: bool,
    progress: bool,
    crops: feature_cache.FeatureCrops | None = None,
):
    """Load or compute the feature cache; computation is split over processes by episode."""
    inputs = feature_cache.extractor_inputs(extractor, identity.weights_sha256)
    key, description = feature_cache.cache_key(inputs, demos, workspace.head, mode, crops)
    folder = feature_cache.cache_dir()
    if rebuild and accelerator.is_main_process:
        for suffix in (".safetensors", ".json"):
            (folder / f"{key}{suffix}").unlink(missing_ok=True)
    accelerator.wait_for_everyone()
    cached = feature_cache.load_cached(key, description, folder)
    if cached is not None:
        return cached, True
    from tqdm.auto import tqdm

    episodes = feature_cache.episodes_of_rank(len(demos.episodes), accelerator.process_index, accelerator.num_processes)
    frames = sum(len(demos.episodes[e]) for e in episodes)
    bar = tqdm(total=frames, desc="caching features", unit="frame", disable=not (progress and accelerator.is_main_process))
    part = feature_cache.compute_features(extractor, demos, workspace.head, mode, episodes, progress=bar.update, crops=crops)
    bar.close()
    if accelerator.num_processes > 1:
        from accelerate.utils import gather_object

        parts = gather_object([part])
        part = {name: torch.cat([p[name] for p in parts]) for name in part}
    if accelerator.is_main_process:
        feature_cache.save_cached(key, description, part, folder)
    accelerator.wait_for_everyone()
    return feature_cache.load_cached(key, description, folder), False


@dataclass(frozen=True)
class Augmentation:
    """What one training step perturbs in this process's slice of the batch."""

    images: torch.Generator | None  # draws the crops/colour jitter of a trained backbone's views
    proprio_offset: torch.Tensor | None  # (slice, P) noise added to normalized proprio
    feature_copy: torch.Tensor | None = None  # (slice,) which cached copy of each frame (--feature-crops)
    keep_u: torch.Tensor | None = None  # (slice,) False where u* is zeroed (--universal-action-dropout)
    crop_area: tuple[float, float] = CROP_AREA
    crop_aspect: tuple[float, float] = CROP_ASPECT


def _loss_of(model, tensors: TrainingTensors, index: torch.Tensor, config, augment: Augmentation | None = None) -> torch.Tensor:
    """Loss on the frames `index`, on inputs perturbed as `augment` says (training batches only)."""
    proprio = tensors.proprio[index] if tensors.proprio is not None else None
    targets, past_end = tensors.targets[index], tensors.past_end[index]
    # Validation (no augment) reads the frames themselves, copy 0.
    which = None
    if tensors.feature_copies:
        which = (augment.feature_copy if augment is not None else torch.zeros_like(index)).to(index.device)
    vision = tensors.vision[index] if which is None else tensors.vision[index, which]
    if augment is not None and augment.images is not None:
        vision = augment_views(vision.cpu(), augment.images, augment.crop_area, augment.crop_aspect).to(vision.device)
    if augment is not None and augment.proprio_offset is not None:
        proprio = proprio + augment.proprio_offset.to(proprio.device)
    if tensors.u is None:
        u = (tensors.primary[index], [tensors.instructions[i] for i in index.tolist()])
    else:
        u = tensors.u[index] if which is None else tensors.u[index, which]
        if augment is not None and augment.keep_u is not None:
            u = u * augment.keep_u.to(u.device)[:, None]
    output = model(vision, u, proprio, targets, past_end)
    return head_loss(output, targets, past_end, config).total


@torch.no_grad()
def validation_loss(model, tensors: TrainingTensors, frames: np.ndarray, config, batch: int = 256) -> float | None:
    if len(frames) == 0:
        return None
    model.eval()
    losses, weights = [], []
    for start in range(0, len(frames), batch):
        index = torch.as_tensor(frames[start : start + batch])
        losses.append(float(_loss_of(model, tensors, index, config)))
        weights.append(len(index))
    model.train()
    return float(np.average(losses, weights=weights))


def train_head(
    workspace: Workspace,
    dataset: Path,
    out: Path,
    extractor,
    config: TrainConfig,
    *,
    head_name: str | None = None,
    resume: bool = False,
    rebuild_cache: bool = False,
    progress: bool = True,
    accelerator=None,
) -> TrainResult:
    """Train head `head_name` (default ROBOT_INTERFACE) into `out`; one run per head and folder at a
    time (a second is refused, naming the first's pid)."""
    from accelerate import Accelerator

    accelerator = accelerator or Accelerator(
        cpu=not torch.cuda.is_available(), mixed_precision="bf16" if torch.cuda.is_available() else "no"
    )
    head_name = head_name or f"{workspace.robot.name}_{workspace.robot.interface}"
    out = Path(out)
    # The main process alone writes, so it alone holds the lock.
    lock = (
        exclusive(out / f".{head_name}.lock", f"head {head_name!r} in {out}") if accelerator.is_main_process else contextlib.nullcontext()
    )
    with lock:
        return _train_head(workspace, dataset, out, extractor, config, head_name, resume, rebuild_cache, progress, accelerator)


def _refuse_overwriting(out: Path, head_name: str, state_folder: Path, resume: bool) -> None:
    """Neither a fresh run nor a --resume may replace a finished head or another run's state."""
    finished_files = [
        path.name for path in (out / f"{head_name}{suffix}" for suffix in (METADATA_SUFFIX, WEIGHTS_SUFFIX, RECORD_SUFFIX)) if path.exists()
    ]
    if not resume and (load_state_meta(state_folder) is not None or finished_files):
        raise UniactError(f"{out} already holds head {head_name!r}; pass --resume to continue it or choose another --out")
    if resume and load_state_meta(state_folder) is None and finished_files:
        # Training from scratch would overwrite a finished head with a new one.
        raise UniactError(
            f"--resume: {state_folder} holds no saved training state for head {head_name!r}, but {out} holds its "
            f"trained files ({', '.join(finished_files)}); remove them or choose another --out to start afresh"
        )


def _training_tensors(
    demos: Demos, cached, normalizer: Normalizer, workspace: Workspace, config: TrainConfig, device: torch.device
) -> TrainingTensors:
    """The whole dataset as the tensors a step indexes, on the training device."""
    extractor_trains = config.extractor_lora_rank is not None
    targets, past_end = action_chunks(demos.actions, demos.episode_index, workspace.head.chunk_length, demos.later_actions)
    return TrainingTensors(
        vision=(load_views(demos, workspace.head.backbone_cameras) if config.train_vision_backbone else cached.vision).to(device),
        u=None if extractor_trains else (cached.u if config.universal_action else torch.zeros_like(cached.u)).to(device),
        proprio=normalized_proprio(normalizer, demos.proprio, device) if demos.proprio is not None else None,
        targets=torch.as_tensor(normalizer.normalize_actions(targets), dtype=torch.float32, device=device).masked_fill(
            torch.as_tensor(past_end, device=device)[..., None], 0.0
        ),
        past_end=torch.as_tensor(past_end, device=device),
        primary=load_views(demos, [workspace.head.extractor_camera])[:, 0].to(device) if extractor_trains else None,
        instructions=demos.instructions if extractor_trains else None,
        feature_copies=config.feature_crops > 0,
    )


def _augmentation_source(config: TrainConfig, proprio_noise: torch.Tensor | None, process_index: int):
    """augmentation(step, batch_slice) -> Augmentation | None. Generators per step: augmentation never
    shifts the shared batch stream, and a resumed run draws the same crops and noise without saving
    any augmentation state. Proprio noise is drawn for the whole batch and sliced, so N processes
    add exactly the noise one process adds."""

    def augmentation(at_step: int, batch_slice: slice) -> Augmentation | None:
        def draws(stream: int) -> torch.Generator:
            # ints hash the same in every process; the stream keeps each augmentation's draws its own
            return torch.Generator().manual_seed(hash((config.seed, at_step, stream)) & 0x7FFFFFFF)

        # Images by process (each crops its own slice's views); the rest whole-batch, then sliced.
        images = draws(process_index) if config.train_vision_backbone else None
        offset = None
        if proprio_noise is not None:
            offset = (torch.randn(config.batch_size, len(proprio_noise), generator=draws(-1)) * proprio_noise)[batch_slice]
        which = None
        if config.feature_crops:
            which = torch.randint(config.feature_crops + 1, (config.batch_size,), generator=draws(-2))[batch_slice]
        keep_u = None
        if config.universal_action_dropout:
            keep_u = (torch.rand(config.batch_size, generator=draws(-3)) >= config.universal_action_dropout)[batch_slice]
        if images is None and offset is None and which is None and keep_u is None:
            return None
        return Augmentation(
            images=images,
            proprio_offset=offset,
            crop_area=config.crop_area,
            crop_aspect=config.crop_aspect,
            feature_copy=which,
            keep_u=keep_u,
        )

    return augmentation


@contextlib.contextmanager
def _step_threads(workspace: Workspace, config: TrainConfig, device: torch.device):
    """One thread for the small steps of an MLP on cached features: a second thread gains little (the
    closed-loop head: 7 vs 5 ms idle) and costs much when the machine is shared (the paper head: 2 ms
    with one thread, 60 ms with two)."""
    threads = torch.get_num_threads()
    small_steps = workspace.head.type == "mlp" and not (config.train_vision_backbone or config.extractor_lora_rank is not None)
    if device.type == "cpu" and small_steps:
        torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _save_trained_head(
    out: Path, head_name: str, model: TrainedModel, workspace: Workspace, interface, normalization, identity, config, state_names
) -> None:
    metadata = HeadMetadata.for_head(
        model.head,
        robot=workspace.robot.name,
        interface=interface.name,
        action_names=interface.action_names,
        normalization=normalization,
        extractor=identity,
        action_bounds=interface.bounds if isinstance(interface, RawInterface) else None,
        recorded_state_names=state_names,
    ).model_copy(
        update={
            "vision_backbone": "fine-tuned" if model.vision_backbone is not None else "extractor",
            "universal_action": config.universal_action,
            "extractor_lora": model.extractor_lora.spec if model.extractor_lora is not None else None,
        }
    )
    save_head(out, head_name, model.head, metadata, vision_backbone=model.vision_backbone, extractor_lora=model.extractor_lora)


def _train_head(
    workspace: Workspace,
    dataset: Path,
    out: Path,
    extractor,
    config: TrainConfig,
    head_name: str,
    resume: bool,
    rebuild_cache: bool,
    progress: bool,
    accelerator,
) -> TrainResult:
    state_folder = out / TRAIN_STATE_DIR / head_name
    _refuse_overwriting(out, head_name, state_folder, resume)
    if config.batch_size % accelerator.num_processes:
        raise UniactError(f"batch size {config.batch_size} is not divisible by {accelerator.num_processes} processes")

    demos = open_demos(dataset, workspace)
    interface = demos.interface
    extractor = extractor.to(accelerator.device).eval()
    identity = extractor.identity()
    started = time.perf_counter()
    mode = feature_cache.vision_mode(workspace.head, config.train_vision_backbone)
    # Built with extractor LoRA too: its vision features are still used (unless the backbone trains)
    # and its key, which covers the extractor and the data, is what --resume checks.
    cached, cache_hit = build_features(extractor, identity, demos, workspace, mode, accelerator, rebuild_cache, progress, config.crops())
    cache_seconds = time.perf_counter() - started

    gripper_dims = interface.gripper_indices
    proprio_grippers = interface.proprio_gripper_columns if demos.proprio is not None else None
    normalization, floored = fit_normalization(config.normalization, demos.actions, gripper_dims, demos.proprio, proprio_grippers)
    if floored:
        warnings.warn(
            f"nearly constant action dimensions get the scale floor: {', '.join(interface.action_names[d] for d in floored)}", stacklevel=2
        )
    device = accelerator.device
    tensors = _training_tensors(demos, cached, Normalizer(normalization), workspace, config, device)
    train_episodes, validation_episodes = split_episodes(len(demos.episodes), config.validation_fraction, config.seed)
    train_frames = torch.as_tensor(_frames_of(demos, train_episodes), device=device)
    validation_frames = _frames_of(demos, validation_episodes)

    torch.manual_seed(config.seed)
    proprio_dim = demos.proprio.shape[1] if demos.proprio is not None else 0
    backbone = copy.deepcopy(extractor.vision_backbone).float().train() if config.train_vision_backbone else None
    head = build_head(workspace.head, interface.action_dim, proprio_dim)
    # On a copy, so the caller's extractor stays as it was; the copy's base weights stay in eval mode.
    extractor_lora = (
        ExtractorLora(copy.deepcopy(extractor), lora_spec(extractor, config.extractor_lora_rank))
        if config.extractor_lora_rank is not None
        else None
    )
    model = TrainedModel(head, backbone, extractor_lora).to(device)
    optimizer = config.adamw(model.parameters())
    generator = torch.Generator().manual_seed(config.seed)
    augmentation = _augmentation_source(config, normalized_proprio_noise(config.proprio_noise, normalization), accelerator.process_index)

    step, rows = 0, []
    trained_head = workspace.head.trained_fields()
    saved = load_state_meta(state_folder) if resume else None
    if saved is not None:
        # Checked before loading: another head.yaml gives tensors of other shapes, or the same shapes trained otherwise.
        if saved.get("head", trained_head) != trained_head:
            raise UniactError(f"{state_folder}: saved run trained another {HEAD_FILE}; start a new --out instead of --resume")
        if saved["config"] != config.resume_relevant() or saved["cache_key"] != cached.key:
            raise UniactError(f"{state_folder}: saved run used other settings or data; start a new --out instead of --resume")
        recorded = TrainResult.recorded(out / f"{head_name}{RECORD_SUFFIX}") if saved["step"] >= config.steps else None
        if recorded is not None and recorded.steps == saved["step"]:
            return recorded  # finished before: nothing to train, and its record keeps the times it took
        step = restore_state(state_folder, model, optimizer, generator)["step"]
        rows = [r for r in read_curves(out / f"{head_name}{CURVES_SUFFIX}.csv") if r["step"] <= step]
    start_step = step
    last_saved = step if saved is not None else None
    model, optimizer = accelerator.prepare(model, optimizer)
    local = config.batch_size // accelerator.num_processes
    mine = slice(accelerator.process_index * local, (accelerator.process_index + 1) * local)
    running = []  # the losses since the last log row
    last_loss = rows[-1]["train_loss"] if rows else math.nan

    def checkpoint(at_step: int) -> None:
        nonlocal last_saved
        if accelerator.is_main_process:
            save_state(
                state_folder,
                at_step,
                accelerator.unwrap_model(model),
                optimizer,
                generator,
                {"config": config.resume_relevant(), "cache_key": cached.key, "head": trained_head},
            )
            write_curves(out, rows, f"{head_name}{CURVES_SUFFIX}")
        last_saved = at_step
        accelerator.wait_for_everyone()

    def train_step(at_step: int) -> None:
        index = train_frames[torch.randint(len(train_frames), (config.batch_size,), generator=generator)]
        loss = _loss_of(model, tensors, index[mine], workspace.head, augmentation(at_step, mine))
        optimizer.zero_grad(set_to_none=True)
        accelerator.backward(loss)
        grad_norm = float(accelerator.clip_grad_norm_(model.parameters(), config.grad_clip))
        loss_value = loss.item()
        # The gradient norm is over the all-reduced gradient, so every process stops at the same step.
        if not (math.isfinite(loss_value) and math.isfinite(grad_norm)):
            kept = (
                f"the last good checkpoint, step {last_saved}, is kept in {state_folder}"
                if last_saved is not None
                else f"no checkpoint was saved yet (every {config.checkpoint_every} steps)"
            )
            raise NonFiniteLoss(
                f"training {head_name}: the loss is {loss_value} (gradient norm {grad_norm}) at step {at_step + 1}; stopped before it "
                f"changed the weights, and {kept}. Lower --lr (in another --out: --resume keeps a run's settings) or check the "
                f"dataset for outliers"
            )
        optimizer.step()
        running.append(loss_value)

    def log(at_step: int) -> dict[str, str]:
        nonlocal last_loss
        last_loss = sum(running) / len(running)
        running.clear()
        validation = (
            validation_loss(accelerator.unwrap_model(model), tensors, validation_frames, workspace.head)
            if at_step % config.validate_every == 0 or at_step == config.steps
            else None
        )
        rows.append({"step": at_step, "train_loss": last_loss, "validation_loss": validation})
        return {"loss": f"{last_loss:.4f}"} | ({"val": f"{validation:.4f}"} if validation is not None else {})

    model.train()
    train_started = time.perf_counter()
    with _step_threads(workspace, config, device):
        step = run_steps(
            step,
            StepCadence(config.steps, log_every=max(1, min(100, config.steps // 50)), checkpoint_every=config.checkpoint_every),
            train_step,
            log,
            checkpoint,
            description=f"training {head_name}",
            show_progress=progress and accelerator.is_main_process,
        )
    train_seconds = time.perf_counter() - train_started
    checkpoint(step)

    if accelerator.is_main_process:
        _save_trained_head(
            out,
            head_name,
            accelerator.unwrap_model(model).cpu(),
            workspace,
            interface,
            normalization,
            identity,
            config,
            demos.recorded_state_names,
        )
    accelerator.wait_for_everyone()
    result = TrainResult(
        head_folder=str(out),
        head_name=head_name,
        steps=step,
        steps_run=step - start_step,
        train_seconds=round(train_seconds, 3),
        cache_seconds=round(cache_seconds, 3),
        cache_hit=cache_hit,
        frames=demos.num_frames,
        episodes=len(demos.episodes),
        train_loss=last_loss,
        validation_loss=next((r["validation_loss"] for r in reversed(rows) if r["validation_loss"] is not None), None),
        floored_dimensions=[interface.action_names[d] for d in floored],
    )
    if accelerator.is_main_process:
        write_text_atomic(out / f"{head_name}{RECORD_SUFFIX}", json.dumps(result.to_json(), indent=2) + "\n")
    return result
