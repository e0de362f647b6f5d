"""Pretraining uniact-mini on several domains: `uniact-adapt pretrain --config CONFIG`.

The paper's scheme: every step draws ONE domain by weight (from a generator seeded alike on every
process, so all processes agree), a batch of its training frames, runs the extractor in SOFT mode
(Gumbel-softmax at the scheduled temperature, 2.0 → 0.5 over the run) and the shared vision
backbone, and decodes with that domain's own MLP head, which sees the backbone's pooled tokens ⊕
u* like the official MLP head. Loss: Huber on the domain's normalized actions (each domain has
its own normalization, fitted on its training episodes at the start), masked past the episode
end; AdamW, gradient clipping 1.0. Training batches get the official image augmentation
(`training/augment.py`). Extractor, codebook and backbone learn on every step; a head only on its
domain's steps.

Outputs in `out`: `.state/` (resumable exactly on a CPU: weights, optimizer, generators; `--resume`
continues a killed run as if it had not stopped), `curves.csv` / `curves.png` (mean over domains)
/ `domain_curves.png`, and at the end `extractor.safetensors`, `heads/` (each domain's head as a
head checkpoint, for the language-following check) and the model card `card.json` / `card.md`.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from uniact_adapt.config import write_safetensors_atomic
from uniact_adapt.data.dataset_check import read_info_json
from uniact_adapt.data.normalization import Normalization, Normalizer, fit_normalization, normalized_proprio_noise
from uniact_adapt.data.recording import TCP_SLOT
from uniact_adapt.errors import ConfigError, UniactError
from uniact_adapt.extractors.base import Extractor
from uniact_adapt.extractors.codebook import CODE_DIM, NUM_CODES, CodeMode, TemperatureSchedule, UniversalAction, codebook_usage_penalty
from uniact_adapt.extractors.mini import MiniExtractor
from uniact_adapt.extractors.registry import RUN_HEADS
from uniact_adapt.extractors.vision_backbone import BACKBONE_DIM
from uniact_adapt.heads.base import HeadOutput
from uniact_adapt.heads.checkpoint import HeadMetadata, build_head, save_head
from uniact_adapt.heads.config import HeadConfig
from uniact_adapt.heads.loss import head_loss
from uniact_adapt.interfaces.robot_interface import GRIPPER
from uniact_adapt.pretraining import card as model_card
from uniact_adapt.pretraining.config import DomainConfig, PretrainConfig
from uniact_adapt.pretraining.counterfactuals import counterfactual_goals, episode_object_colours
from uniact_adapt.pretraining.frames import DomainFrames, open_frame_store, read_frame_vectors
from uniact_adapt.pretraining.refinement import refine_heads
from uniact_adapt.sim.tasks import get_task
from uniact_adapt.training.augment import augment_views_and_crops, positions_after_crop
from uniact_adapt.training.curves import write_curves
from uniact_adapt.training.demos import action_chunks, split_episodes
from uniact_adapt.training.loop import StepCadence, run_steps
from uniact_adapt.training.state import load_state_meta, restore_state, save_state

STATE_DIR = ".state"
RECORDING_INFO = "meta/uniact.json"  # written by `uniact-adapt collect`: robot, interface, task
VALIDATION_BATCH = 256


class RecordedTask(NamedTuple):
    name: str
    variant: str | None


@dataclass
class Domain:
    """A domain ready to train on: its frames, split, normalized targets and head settings."""

    config: DomainConfig
    frames: DomainFrames
    train_frames: np.ndarray
    held_out_frames: np.ndarray
    targets: torch.Tensor  # (N, chunk, A) normalized actions, zero past the episode end
    past_end: torch.Tensor  # (N, chunk) bool
    normalization: Normalization
    head_config: HeadConfig
    store_tasks: list[RecordedTask | None]  # the simulated task each frame store's dataset records (None: it says none)
    proprio: torch.Tensor | None = None  # (N, P) normalized proprio, when the recipe's heads read it
    proprio_noise: torch.Tensor | None = None  # (P,) std of training noise on normalized proprio
    # (N, slots, 3) image positions (x, y, filled) of the TCP slots then the object slots, when
    # the recipe trains the object-position term
    pixels: torch.Tensor | None = None
    tcp_slots: int = 0
    # (N, objects) palette index of each object slot, -1 where empty or not nameable, when the
    # recipe trains counterfactual goals (object_colours)
    object_colours: torch.Tensor | None = None
    # The first frames of every training episode, when the recipe runs the goal warm-up
    goal_warmup_frames: np.ndarray | None = None

    @property
    def proprio_dim(self) -> int:
        return 0 if self.proprio is None else self.proprio.shape[1]

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def tasks(self) -> list[str]:
        return sorted({task.name for task in self.store_tasks if task})

    def summary(self, probability: float, recipe_dir: Path) -> dict:
        """This domain's row of the card's data mix (dataset paths relative to the recipe's folder)."""
        held_out = len(np.unique(self.frames.episode_index[self.held_out_frames]))
        return {
            "name": self.name,
            "arm": self.config.arm,
            "interface": self.config.interface,
            "weight": self.config.weight,
            "sampling_probability": probability,
            "datasets": [
                {"path": os.path.relpath(path, recipe_dir), "fingerprint": store.dataset_fingerprint, "frames": store.num_frames}
                for path, store in zip(self.config.datasets, self.frames.stores)
            ],
            "frames": self.frames.num_frames,
            "episodes": len(self.frames.episodes),
            "held_out_episodes": held_out,
            "action_names": self.frames.action_names,
            "chunk_length": self.config.chunk_length,
            "tasks": self.tasks,
            "instructions": self.frames.instructions,
        }

    @property
    def fingerprints(self) -> list[str]:
        return [store.dataset_fingerprint for store in self.frames.stores]


def _recorded_task(domain: DomainConfig, dataset: Path, field: str, config_path: Path) -> RecordedTask | None:
    """The task a collected dataset records; the arm and interface it records must be the config's."""
    path = dataset / RECORDING_INFO
    if not path.is_file():
        return None
    recording = json.loads(path.read_text())
    recorded = {"arm": recording.get("robot", {}).get("name"), "interface": recording.get("interface")}
    for name, value in recorded.items():
        if value is not None and value != getattr(domain, name):
            raise ConfigError(
                str(config_path), field, f"{dataset} was recorded with {name} {value!r}, the domain says {getattr(domain, name)!r}"
            )
    return RecordedTask(recording["task"], recording.get("variant")) if recording.get("task") else None


def prepare_domain(config: PretrainConfig, index: int, config_path: Path, progress: bool) -> Domain:
    domain = config.domains[index]
    tasks, stores, proprio, pixels = [], [], [], []
    other_views = tuple([] for _ in domain.extra_camera_keys)
    for position, dataset in enumerate(domain.datasets):
        field = f"domains[{index}].datasets[{position}]"
        try:
            read_info_json(dataset)
        except UniactError as error:
            raise ConfigError(str(config_path), field, str(error)) from None
        tasks.append(_recorded_task(domain, dataset, field, config_path))
        for view, camera_key in zip((stores, *other_views), (domain.camera_key, *domain.extra_camera_keys)):
            try:
                view.append(open_frame_store(dataset, config.frame_dir, config.model.image_size, camera_key, domain.action_key, progress))
            except UniactError as error:
                raise ConfigError(str(config_path), field, str(error)) from None
        for wanted, key_field, read in [(config.use_proprio, "proprio_key", proprio), (config.reads_pixels, "pixels_key", pixels)]:
            if not wanted:
                continue
            try:
                read.append(read_frame_vectors(dataset, getattr(domain, key_field)))
            except UniactError as error:
                raise ConfigError(str(config_path), f"domains[{index}].{key_field}", str(error)) from None
            if read[-1][1] != read[0][1]:
                raise ConfigError(
                    str(config_path),
                    field,
                    f"{getattr(domain, key_field)} names {read[-1][1]} differ from {read[0][1]} of the domain's first dataset",
                )

    def joined(read: list) -> tuple[np.ndarray, list[str]] | None:
        return (np.concatenate([values for values, _ in read]), read[0][1]) if read else None

    return build_domain(config, domain, DomainFrames.join(stores, other_views), tasks, joined(proprio), joined(pixels))


def gripper_dimensions(names: list[str]) -> list[int]:
    return [i for i, name in enumerate(names) if name == GRIPPER or name.endswith(f".{GRIPPER}")]


def build_domain(
    config: PretrainConfig,
    domain: DomainConfig,
    frames: DomainFrames,
    store_tasks: list[RecordedTask | None],
    proprio: tuple[np.ndarray, list[str]] | None = None,
    pixels: tuple[np.ndarray, list[str]] | None = None,
) -> Domain:
    """Split a domain's episodes, fit its normalization on the training ones and build its targets.
    `proprio`: (N, P) values and their names, needed when the recipe's heads read proprio;
    `pixels`: (N, 3 · slots) image positions and their names (`collect`'s observation.pixels), needed
    when the recipe trains the object- or goal-position term."""
    train_episodes, held_out_episodes = split_episodes(len(frames.episodes), config.held_out_fraction, config.seed)
    if len(train_episodes) == 0:
        raise UniactError(f"domain {domain.name!r} has no episode left for training (its datasets hold {len(frames.episodes)})")

    def frames_of(episodes: np.ndarray) -> np.ndarray:
        return np.concatenate([frames.episodes[e] for e in episodes]) if len(episodes) else np.zeros(0, dtype=np.int64)

    train_frames = frames_of(train_episodes)
    names = frames.action_names
    if config.use_proprio and (proprio is None or len(proprio[0]) != frames.num_frames):
        raise UniactError(f"domain {domain.name!r}: its heads read proprio, which needs one proprio row per frame")
    train_proprio, proprio_grippers = (proprio[0][train_frames], gripper_dimensions(proprio[1])) if config.use_proprio else (None, None)
    normalization, floored = fit_normalization(
        config.normalization, frames.actions[train_frames], gripper_dimensions(names), train_proprio, proprio_grippers
    )
    if floored:
        warnings.warn(
            f"domain {domain.name}: action dimensions {', '.join(names[d] for d in floored)} are "
            "nearly constant in the training episodes; their scale was raised to the floor",
            stacklevel=2,
        )
    targets, past_end = action_chunks(frames.actions, frames.episode_index, domain.chunk_length)
    normalized = torch.as_tensor(Normalizer(normalization).normalize_actions(targets), dtype=torch.float32)
    past_end = torch.as_tensor(past_end)
    head_config = HeadConfig(
        type="mlp",
        chunk_length=domain.chunk_length,
        huber_delta=config.huber_delta,
        mlp=config.head,
        use_proprio=config.use_proprio,
        execution=config.execution,
        backbone_cameras=domain.backbone_cameras,
    )
    if config.reads_pixels and (pixels is None or len(pixels[0]) != frames.num_frames):
        raise UniactError(f"domain {domain.name!r}: the object- and goal-position terms need one row of object pixels per frame")
    pixel_rows = None if pixels is None else torch.as_tensor(pixels[0], dtype=torch.float32).view(frames.num_frames, -1, 3)
    tcp_slots = 0 if pixels is None else sum(name.endswith(f"{TCP_SLOT}.x") for name in pixels[1])
    colours = object_colours(frames, pixel_rows, tcp_slots, store_tasks) if config.goal_counterfactual_share > 0 else None
    normalized_proprio = None
    if config.use_proprio:
        normalized_proprio = torch.as_tensor(Normalizer(normalization).normalize_proprio(proprio[0]), dtype=torch.float32)
    return Domain(
        config=domain,
        frames=frames,
        train_frames=train_frames,
        held_out_frames=frames_of(held_out_episodes),
        targets=normalized.masked_fill(past_end[..., None], 0.0),
        past_end=past_end,
        normalization=normalization,
        head_config=head_config,
        store_tasks=store_tasks,
        proprio=normalized_proprio,
        proprio_noise=normalized_proprio_noise(config.proprio_noise, normalization) if config.use_proprio else None,
        pixels=pixel_rows,
        tcp_slots=tcp_slots,
        object_colours=colours,
        goal_warmup_frames=frames.first_frames(train_episodes, config.goal_warmup_frames) if config.goal_warmup_steps else None,
    )


def object_colours(frames: DomainFrames, pixels: torch.Tensor, tcp_slots: int, store_tasks: list[RecordedTask | None]) -> torch.Tensor:
    """(N, objects) palette index of every frame's object slots, read on its episode's first frame
    (counterfactuals.py); -1 for empty slots and for objects the task's instructions cannot name
    in the named cube's place (`Task.nameable_cubes`)."""
    firsts = frames.first_frames(np.arange(len(frames.episodes)))
    per_episode = episode_object_colours(frames.images(firsts), pixels[torch.as_tensor(firsts)], tcp_slots)
    nameable = np.array([get_task(task.name).nameable_cubes(task.variant) if task and task.variant else 0 for task in store_tasks])
    per_episode[torch.as_tensor(np.arange(per_episode.shape[1])[None] >= nameable[frames.store_of[firsts]][:, None])] = -1
    return per_episode[torch.as_tensor(frames.episode_index)]


@dataclass
class PositionGuesses:
    """The training aids' guesses, None where the recipe does not train them."""

    objects: torch.Tensor | None = None  # (B, slots, 2): the object-position MLP's, from the pooled backbone token
    goal: torch.Tensor | None = None  # (B, 2): the goal-position MLP's, from u*
    counterfactual_goal: torch.Tensor | None = None  # (C, 2): the same, from u* of the counterfactual instructions


@dataclass(frozen=True)
class Counterfactuals:
    """Frames of a batch the goal term also sees with another cube named (counterfactuals.py)."""

    rows: torch.Tensor  # (C,) positions in the batch
    instructions: list[str]  # C instructions
    named: torch.Tensor  # (C,) the object slot each names


class PretrainModel(nn.Module):
    """The extractor (with its codebook and vision backbone), one MLP head per domain, and the
    object- and goal-position MLPs when the recipe trains those terms (training aids: not shipped)."""

    def __init__(
        self, extractor: Extractor, heads: dict[str, nn.Module], object_head: nn.Module | None = None, goal_head: nn.Module | None = None
    ):
        super().__init__()
        self.extractor = extractor
        self.heads = nn.ModuleDict(heads)
        self.object_head = object_head
        self.goal_head = goal_head

    def forward(
        self,
        views: torch.Tensor,
        instructions: list[str],
        domain: str,
        mode: CodeMode,
        temperature: float,
        proprio: torch.Tensor | None = None,
        counterfactuals: Counterfactuals | None = None,
        goal_only: bool = False,
    ) -> tuple[HeadOutput | None, UniversalAction, PositionGuesses]:
        """The domain head's output, the universal action, and the training aids' guesses, from
        (B, V, 3, S, S) views, the extractor's camera first; `goal_only`: the universal action and
        the goal guess alone (the goal warm-up's pass)."""
        images = views[:, 0]
        universal = self.extractor(images, instructions, mode=mode, temperature=temperature)
        if goal_only:
            return None, universal, PositionGuesses(goal=self.goal_head(universal.u))
        vision = self.extractor.encode_views(views)
        # The recorded object positions are the extractor camera's: its view's tokens alone.
        guesses = PositionGuesses(
            objects=None if self.object_head is None else self.object_positions(vision.tokens[:, 0].mean(dim=1)),
            goal=None if self.goal_head is None else self.goal_head(universal.u),
        )
        if counterfactuals is not None:
            named = self.extractor(images[counterfactuals.rows], counterfactuals.instructions, mode=mode, temperature=temperature)
            guesses.counterfactual_goal = self.goal_head(named.u)
        return self.heads[domain](vision.tokens, universal.u, proprio), universal, guesses

    def object_positions(self, pooled: torch.Tensor) -> torch.Tensor:
        """(B, 512) pooled backbone tokens → the object-position MLP's (B, slots, 2) guess."""
        return self.object_head(pooled).unflatten(-1, (-1, 2))


POSITION_MLP_HIDDEN = 256


def _position_mlp(width: int, slots: int) -> nn.Module:
    return nn.Sequential(nn.Linear(width, POSITION_MLP_HIDDEN), nn.GELU(), nn.Linear(POSITION_MLP_HIDDEN, 2 * slots))


def object_mlp(slots: int) -> nn.Module:
    """The object-position MLP: the pooled backbone token (512) → the image position (x, y) of each pixel slot."""
    return _position_mlp(BACKBONE_DIM, slots)


def goal_mlp() -> nn.Module:
    """The goal-position MLP: u* (128) → the instruction's object's image position (2)."""
    return _position_mlp(CODE_DIM, 1)


def build_model(config: PretrainConfig, domains: list[Domain]) -> PretrainModel:
    torch.manual_seed(config.seed)
    extractor = MiniExtractor(config.model)
    heads = {d.name: build_head(d.head_config, len(d.frames.action_names), d.proprio_dim) for d in domains}
    object_head = None
    if config.object_loss_weight > 0:
        slots = {d.name: d.pixels.shape[1] for d in domains}
        if len(set(slots.values())) > 1:
            raise UniactError(f"the object-position term needs the same pixel slots in every domain, got {slots}")
        object_head = object_mlp(next(iter(slots.values())))
    goal_head = goal_mlp() if config.goal_loss_weight > 0 else None
    return PretrainModel(extractor, heads, object_head, goal_head)


def object_targets(pixels: torch.Tensor, tcp_slots: int, crops: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, slots, 3) recorded pixels → (B, slots, 2) targets and their (B, slots) mask. Positions are
    moved by the images' crops; a slot counts where it is filled and inside the (cropped) image.
    The TCP slots stay as recorded; the objects in view follow, sorted by x (a task's object order
    means nothing in the image, left to right is an order any image shows)."""
    positions = pixels[..., :2] if crops is None else positions_after_crop(pixels[..., :2], crops)
    visible = (pixels[..., 2] > 0.5) & (positions.abs() <= 1.0).all(dim=-1)
    objects, objects_visible = positions[:, tcp_slots:], visible[:, tcp_slots:]
    order = torch.argsort(objects[..., 0].masked_fill(~objects_visible, float("inf")), dim=1, stable=True)
    objects = torch.gather(objects, 1, order[..., None].expand_as(objects))
    targets = torch.cat([positions[:, :tcp_slots], objects], dim=1)
    return targets, torch.cat([visible[:, :tcp_slots], torch.gather(objects_visible, 1, order)], dim=1)


def goal_targets(
    pixels: torch.Tensor, tcp_slots: int, crops: torch.Tensor | None, named: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, slots, 3) recorded pixels → (B, 2) image position of the instruction's object (the first
    object slot, or the (B,) `named` object slots, moved by the images' crops) and a (B,) mask:
    filled and inside the (cropped) image."""
    goal = pixels[:, tcp_slots] if named is None else pixels[torch.arange(len(pixels)), tcp_slots + named]
    position = goal[:, :2] if crops is None else positions_after_crop(goal[:, None, :2], crops)[:, 0]
    return position, (goal[:, 2] > 0.5) & (position.abs() <= 1.0).all(dim=-1)


def _masked_position_loss(guess: torch.Tensor, wanted: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    errors = F.huber_loss(guess.float(), wanted.to(guess.device), reduction="none", delta=OBJECT_HUBER_DELTA).sum(-1)
    mask = mask.to(guess.device)
    return (errors * mask).sum() / mask.sum().clamp(min=1)


def choose_domain(probabilities: torch.Tensor, generator: torch.Generator) -> int:
    """One domain index drawn by weight; every process draws the same from equally seeded generators."""
    return int(torch.multinomial(probabilities, 1, generator=generator))


def domain_loss(
    model: nn.Module,
    domain: Domain,
    index: np.ndarray,
    views: torch.Tensor,
    mode: CodeMode,
    temperature: float,
    proprio_offset: torch.Tensor | None = None,
    crops: torch.Tensor | None = None,
    counterfactuals: Counterfactuals | None = None,
) -> tuple[torch.Tensor, UniversalAction, dict[str, torch.Tensor]]:
    """The masked Huber loss of the domain's head on these frames ((B, V, 3, S, S) views already on the device),
    the universal action, and the losses of the training aids the model has ("object", "goal");
    `proprio_offset` (B, P) is training noise added to the normalized proprio, `crops` the (B, 2, 3)
    augmentation of the extractor camera's images; the goal term also counts the `counterfactuals`' guesses."""
    rows = torch.as_tensor(index)
    proprio = None
    if domain.proprio is not None:
        proprio = domain.proprio[rows] if proprio_offset is None else domain.proprio[rows] + proprio_offset
        proprio = proprio.to(views.device)
    output, universal, guesses = model(
        views, domain.frames.instructions_of(index), domain.name, mode, temperature, proprio, counterfactuals
    )
    targets, past_end = domain.targets[rows].to(views.device), domain.past_end[rows].to(views.device)
    aids = {}
    if guesses.objects is not None:
        aids["object"] = _masked_position_loss(guesses.objects, *object_targets(domain.pixels[rows], domain.tcp_slots, crops))
    if guesses.goal is not None:
        guess, (wanted, mask) = guesses.goal, goal_targets(domain.pixels[rows], domain.tcp_slots, crops)
        if guesses.counterfactual_goal is not None:
            chosen = counterfactuals.rows
            other_wanted, other_mask = goal_targets(
                domain.pixels[rows[chosen]], domain.tcp_slots, None if crops is None else crops[chosen], counterfactuals.named
            )
            guess, wanted, mask = (
                torch.cat(pair) for pair in [(guess, guesses.counterfactual_goal), (wanted, other_wanted), (mask, other_mask)]
            )
        aids["goal"] = _masked_position_loss(guess, wanted, mask)
    return head_loss(output, targets, past_end, domain.head_config).total, universal, aids


# Huber threshold of the object- and goal-position terms, in image half-widths (0.05 is about 2.4 px at 96²).
OBJECT_HUBER_DELTA = 0.05


def draw_counterfactuals(
    domain: Domain, index: np.ndarray, share: float, generator: torch.Generator, mine: slice
) -> Counterfactuals | None:
    """Which frames of the batch the goal term also sees with another cube named (about `share` of
    those that have one), as positions in this process's slice `mine`; drawn for the whole batch,
    so N processes draw what one does."""
    chosen = torch.rand(len(index), generator=generator) < share
    instructions, named = counterfactual_goals(
        domain.frames.instructions_of(index), domain.object_colours[torch.as_tensor(index)], generator
    )
    rows = torch.arange(len(index))[mine]
    rows = rows[(chosen & (named > 0))[mine]]
    if len(rows) == 0:
        return None
    return Counterfactuals(rows=rows - mine.start, instructions=[instructions[r] for r in rows.tolist()], named=named[rows])


def training_step(
    trained: nn.Module,
    optimizer: torch.optim.Optimizer,
    accelerator,
    domains: list[Domain],
    probabilities: torch.Tensor,
    generator: torch.Generator,
    config: PretrainConfig,
    temperature: float,
) -> tuple[Domain, float, UniversalAction, dict[str, float]]:
    """One optimizer step on one domain drawn by weight. Every process draws the same domain and
    global batch from its equally seeded generator and trains on its own slice of the batch."""
    domain = domains[choose_domain(probabilities, generator)]
    index = domain.train_frames[torch.randint(len(domain.train_frames), (config.batch_size,), generator=generator).numpy()]
    views, crops = domain.frames.views(index), None
    if config.augment:
        views, crops = augment_views_and_crops(views, generator, config.crop_area, config.crop_aspect)
        crops = crops.unflatten(0, views.shape[:2])[:, 0]
    # Drawn for the whole batch from the shared generator, then sliced: N processes add what one adds.
    offset = (
        None
        if domain.proprio_noise is None
        else torch.randn(config.batch_size, domain.proprio_dim, generator=generator) * domain.proprio_noise
    )
    local = config.batch_size // accelerator.num_processes
    mine = slice(accelerator.process_index * local, (accelerator.process_index + 1) * local)
    counterfactuals = (
        None if domain.object_colours is None else draw_counterfactuals(domain, index, config.goal_counterfactual_share, generator, mine)
    )
    loss, universal, aids = domain_loss(
        trained,
        domain,
        index[mine],
        views[mine].to(accelerator.device),
        "soft",
        temperature,
        None if offset is None else offset[mine],
        None if crops is None else crops[mine],
        counterfactuals,
    )
    total = loss + config.codebook_usage_weight * codebook_usage_penalty(universal.code_logits) if config.codebook_usage_weight else loss
    weights = {"object": config.object_loss_weight, "goal": config.goal_loss_weight}
    for name, aid_loss in aids.items():
        total = total + weights[name] * aid_loss
    optimizer.zero_grad(set_to_none=True)
    accelerator.backward(total)
    accelerator.clip_grad_norm_(trained.parameters(), config.grad_clip)
    optimizer.step()
    return domain, loss.item(), universal, {name: aid_loss.item() for name, aid_loss in aids.items()}


def counterfactuals_in_place(domain: Domain, index: np.ndarray, share: float, generator: torch.Generator) -> tuple[list[str], torch.Tensor]:
    """The frames' instructions, about `share` of them replaced by a counterfactual one, and the
    object slot each names (0: the recorded instruction's object)."""
    instructions, named = list(domain.frames.instructions_of(index)), torch.zeros(len(index), dtype=torch.long)
    counterfactuals = draw_counterfactuals(domain, index, share, generator, slice(0, len(index)))
    if counterfactuals is not None:
        for row, text in zip(counterfactuals.rows.tolist(), counterfactuals.instructions):
            instructions[row] = text
        named[counterfactuals.rows] = counterfactuals.named
    return instructions, named


def goal_warmup_step(
    trained: nn.Module,
    optimizer: torch.optim.Optimizer,
    accelerator,
    domains: list[Domain],
    probabilities: torch.Tensor,
    generator: torch.Generator,
    config: PretrainConfig,
    temperature: float,
) -> tuple[UniversalAction, float]:
    """One optimizer step of the goal warm-up (recipe `goal_warmup_steps`): the goal term alone on
    first frames of one domain drawn by weight, a counterfactual instruction in place of the
    recorded one in about `goal_counterfactual_share` of the rows. Drawn as `training_step` draws."""
    domain = domains[choose_domain(probabilities, generator)]
    candidates = domain.goal_warmup_frames
    index = candidates[torch.randint(len(candidates), (config.batch_size,), generator=generator).numpy()]
    instructions, named = counterfactuals_in_place(domain, index, config.goal_counterfactual_share, generator)
    local = config.batch_size // accelerator.num_processes
    mine = slice(accelerator.process_index * local, (accelerator.process_index + 1) * local)
    images = domain.frames.images(index[mine]).to(accelerator.device)
    _, universal, guesses = trained(images[:, None], instructions[mine], domain.name, "soft", temperature, goal_only=True)
    loss = _masked_position_loss(
        guesses.goal, *goal_targets(domain.pixels[torch.as_tensor(index[mine])], domain.tcp_slots, None, named[mine])
    )
    optimizer.zero_grad(set_to_none=True)
    accelerator.backward(loss)
    accelerator.clip_grad_norm_(trained.parameters(), config.grad_clip)
    optimizer.step()
    return universal, loss.item()


def evenly_spaced(frames: np.ndarray, count: int) -> np.ndarray:
    """At most `count` of the frames, evenly spaced (all of them when there are fewer)."""
    if len(frames) == 0:
        return frames
    return frames[np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(np.int64)]


@torch.no_grad()
def validation_loss(model: PretrainModel, domain: Domain, max_frames: int) -> float | None:
    """Mean loss on (evenly spaced) held-out frames, in HARD mode: what frozen adaptation sees."""
    frames = evenly_spaced(domain.held_out_frames, max_frames)
    if len(frames) == 0:
        return None
    device = next(model.parameters()).device
    total = 0.0
    for start in range(0, len(frames), VALIDATION_BATCH):
        index = frames[start : start + VALIDATION_BATCH]
        loss, _, _ = domain_loss(model, domain, index, domain.frames.views(index).to(device), "hard", 1.0)
        total += float(loss) * len(index)
    return total / len(frames)


def placement_errors(guess: torch.Tensor, pixels: torch.Tensor, tcp_slots: int, image_size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Distances, in pixels of the model's input image, between an object-position guess (B, slots, 2)
    and the recorded (B, slots, 3) pixels of un-augmented images: those of the visible TCP slots,
    then those of the visible object slots."""
    wanted, mask = object_targets(pixels, tcp_slots, None)
    error = (guess - wanted).norm(dim=-1) * image_size / 2
    return error[:, :tcp_slots][mask[:, :tcp_slots]], error[:, tcp_slots:][mask[:, tcp_slots:]]


@torch.no_grad()
def object_position_errors(model: PretrainModel, domains: list[Domain], image_size: int, max_frames: int) -> dict[str, float | None]:
    """Mean distance, in pixels of the model's input image, between the object-position MLP's guess
    and the recorded positions on (evenly spaced) held-out frames of every domain, un-augmented:
    the TCP slots and the object slots apart."""
    distances = {"tcp": [], "objects": []}
    for domain in domains:
        frames = evenly_spaced(domain.held_out_frames, max_frames)
        for start in range(0, len(frames), VALIDATION_BATCH):
            index = frames[start : start + VALIDATION_BATCH]
            guess = model.object_positions(model.extractor.encode_views(domain.frames.images(index)[:, None]).pooled)
            tcp, objects = placement_errors(guess, domain.pixels[torch.as_tensor(index)], domain.tcp_slots, image_size)
            distances["tcp"].append(tcp)
            distances["objects"].append(objects)
    joined = {name: torch.cat(values) if values else torch.zeros(0) for name, values in distances.items()}
    return {name: float(values.mean()) if len(values) else None for name, values in joined.items()}


def nearer_the_named_object(guess: torch.Tensor, pixels: torch.Tensor, tcp_slots: int) -> torch.Tensor:
    """(B,) bool: the (B, 2) guess lies nearer the instruction's object (the first object slot)
    than every other object in view; False where no other object is in view."""
    objects = pixels[:, tcp_slots:]
    distances = (objects[..., :2] - guess[:, None]).norm(dim=-1).masked_fill(objects[..., 2] < 0.5, float("inf"))
    others = distances[:, 1:].min(dim=1).values
    return others.isfinite() & (distances[:, 0] < others)


@torch.no_grad()
def goal_position_scores(model: PretrainModel, domains: list[Domain], image_size: int, max_frames: int) -> dict[str, float | None]:
    """What the goal-position MLP says from HARD u* (what a frozen extractor gives), un-augmented:
    its mean distance, in pixels of the model's input image, to the instruction's object on
    (evenly spaced) held-out frames of every domain, and how often it lies nearer that object
    than any other on the first frame of every held-out episode: the arm at home, where only
    the instruction tells the objects apart."""
    distances, chosen = [], []
    for domain in domains:
        firsts = domain.frames.first_frames(np.unique(domain.frames.episode_index[domain.held_out_frames]))
        for frames, scores in [(evenly_spaced(domain.held_out_frames, max_frames), distances), (firsts, chosen)]:
            for start in range(0, len(frames), VALIDATION_BATCH):
                index = frames[start : start + VALIDATION_BATCH]
                universal = model.extractor(domain.frames.images(index), domain.frames.instructions_of(index), mode="hard")
                guess, pixels = model.goal_head(universal.u).float().cpu(), domain.pixels[torch.as_tensor(index)]
                if scores is chosen:
                    scores.append(nearer_the_named_object(guess, pixels, domain.tcp_slots).float())
                else:
                    wanted, mask = goal_targets(pixels, domain.tcp_slots, None)
                    scores.append(((guess - wanted).norm(dim=-1) * image_size / 2)[mask])

    def mean(scores: list[torch.Tensor]) -> float | None:
        joined = torch.cat(scores) if scores else torch.zeros(0)
        return float(joined.mean()) if len(joined) else None

    return {"held_out_error_px": mean(distances), "first_frames_nearer_named": mean(chosen)}


@dataclass
class IntervalStats:
    """Training losses and chosen codes since the last curve row (saved with the state, so a resumed
    run logs exactly what an uninterrupted one would)."""

    loss_sum: dict[str, float] = field(default_factory=dict)
    steps: dict[str, int] = field(default_factory=dict)
    kl_sum: float = 0.0
    codes: list[int] = field(default_factory=list)
    object_loss_sum: float = 0.0
    goal_loss_sum: float = 0.0
    goal_warmup_steps: int = 0

    def add(self, domain: str, loss: float, universal: UniversalAction, aids: dict[str, float] | None = None) -> None:
        self.loss_sum[domain] = self.loss_sum.get(domain, 0.0) + loss
        self.object_loss_sum += (aids or {}).get("object", 0.0)
        self.goal_loss_sum += (aids or {}).get("goal", 0.0)
        self.steps[domain] = self.steps.get(domain, 0) + 1
        self._add_codes(universal)

    def add_goal_warmup(self, goal_loss: float, universal: UniversalAction) -> None:
        """A goal warm-up step: a goal loss and codes, no head's loss."""
        self.goal_loss_sum += goal_loss
        self.goal_warmup_steps += 1
        self._add_codes(universal)

    def _add_codes(self, universal: UniversalAction) -> None:
        self.kl_sum += float(universal.kl_to_uniform.detach())
        self.codes = sorted(set(self.codes) | set(universal.code_logits.argmax(dim=-1).tolist()))

    def row(self, step: int, temperature: float, domains: list[str]) -> dict:
        total_steps = sum(self.steps.values())
        all_steps = max(total_steps + self.goal_warmup_steps, 1)
        row = {
            "step": step,
            # None over goal warm-up steps alone: no head trained
            "train_loss": sum(self.loss_sum.values()) / total_steps if total_steps else None,
            "validation_loss": None,
            "temperature": round(temperature, 6),
            "kl_to_uniform": self.kl_sum / all_steps,
            # Distinct argmax codes over the interval's training batches: an early warning of collapse.
            "batch_codes_used": len(self.codes),
            # The object-position term on the training batches (0 when the recipe does not train it).
            "object_loss": self.object_loss_sum / max(total_steps, 1),
            # The goal-position term likewise.
            "goal_loss": self.goal_loss_sum / all_steps,
        }
        for name in domains:
            row[f"train_loss/{name}"] = self.loss_sum[name] / self.steps[name] if self.steps.get(name) else None
        for name in domains:
            row[f"validation_loss/{name}"] = None
        return row


def write_domain_curves(folder: Path, rows: list[dict], domains: list[str]) -> None:
    """domain_curves.png: every domain's training loss (left) and held-out loss (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for kind, axis in zip(("train_loss", "validation_loss"), axes):
        for name in domains:
            points = [(r["step"], r[f"{kind}/{name}"]) for r in rows if r[f"{kind}/{name}"] is not None]
            if points:
                axis.plot(*zip(*points), "o-" if kind == "validation_loss" else "-", label=name, markersize=3)
        axis.set_title("held out (hard codes)" if kind == "validation_loss" else "training (soft codes)")
        axis.set_xlabel("step")
        axis.set_yscale("log")
    axes[0].set_ylabel("masked Huber loss (normalized actions)")
    if axes[1].lines:  # none before the first validation (a goal warm-up's checkpoints)
        axes[1].legend(fontsize=7)
    figure.tight_layout()
    tmp = folder / ".domain_curves.png.tmp"
    figure.savefig(tmp, format="png", dpi=100)
    plt.close(figure)
    tmp.replace(folder / "domain_curves.png")


@dataclass(frozen=True)
class PretrainResult:
    out: str
    steps: int
    train_seconds: float
    frames: int
    loss: dict  # domain → {"train": ..., "validation": ...}
    codes_used: int
    perplexity: float

    def to_json(self) -> dict:
        return asdict(self)


def validates_after(step: int, config: PretrainConfig) -> bool:
    """Whether a run scores the validation loss after `step` steps (goal warm-up included): on a
    logged step, every `validate_every` and at the end; the heads are untrained through the goal
    warm-up, so nothing is validated there."""
    total_steps = config.goal_warmup_steps + config.steps
    logged = step % config.log_every == 0 or step == total_steps
    return logged and step > config.goal_warmup_steps and (step % config.validate_every == 0 or step == total_steps)


def pretrain(
    config: PretrainConfig, config_path: Path, *, resume: bool = False, progress: bool = True, accelerator=None
) -> PretrainResult | None:
    """Train (or continue) the run of this recipe and finish it; the result on the main process, None on the others."""
    from accelerate import Accelerator
    from accelerate.utils import DistributedDataParallelKwargs

    if accelerator is None:
        on_gpu = torch.cuda.is_available()
        # Each step trains one domain's head: the others get no gradient, which DDP must be told.
        accelerator = Accelerator(
            cpu=not on_gpu,
            mixed_precision="bf16" if on_gpu else "no",
            kwargs_handlers=[DistributedDataParallelKwargs(find_unused_parameters=True)],
        )
    out = Path(config.out)
    state_folder = out / STATE_DIR
    if not resume and (load_state_meta(state_folder) is not None or (out / model_card.CARD_JSON).exists()):
        raise UniactError(f"{out} already holds a pretraining run; pass --resume to continue it, or set another `out` in {config_path}")
    if config.batch_size % accelerator.num_processes:
        raise UniactError(f"batch size {config.batch_size} is not divisible by {accelerator.num_processes} processes")

    # The main process decodes frame stores; the others open them once complete.
    domains = []
    for index in range(len(config.domains)):
        if accelerator.is_main_process:
            domains.append(prepare_domain(config, index, config_path, progress))
        accelerator.wait_for_everyone()
        if not accelerator.is_main_process:
            domains.append(prepare_domain(config, index, config_path, progress=False))
    names = [d.name for d in domains]
    fingerprints = {d.name: d.fingerprints for d in domains}

    model = build_model(config, domains)
    model = model.to(accelerator.device)
    optimizer = config.adamw(model.parameters())
    generator = torch.Generator().manual_seed(config.seed)
    step, rows, interval, train_seconds = 0, [], IntervalStats(), 0.0
    saved = load_state_meta(state_folder) if resume else None
    if saved is not None:
        # Compared before loading: weights of another architecture would not even load.
        if saved["config"] != config.resume_relevant() or saved["data"] != fingerprints:
            raise UniactError(
                f"{state_folder}: the saved run used other settings or data; set another `out` in {config_path} instead of --resume"
            )
        meta = restore_state(state_folder, model, optimizer, generator)
        step, rows, train_seconds = meta["step"], meta["rows"], meta["train_seconds"]
        interval = IntervalStats(**meta["interval"])
    # The goal warm-up's steps come first, each stage with its own temperature schedule.
    warmup, total_steps = config.goal_warmup_steps, config.goal_warmup_steps + config.steps
    warmup_schedule = (
        TemperatureSchedule(warmup, config.temperature_start, config.temperature_end, steps_done=min(step, warmup)) if warmup else None
    )
    schedule = TemperatureSchedule(config.steps, config.temperature_start, config.temperature_end, steps_done=max(step - warmup, 0))
    probabilities = torch.tensor([d.config.weight for d in domains], dtype=torch.float64)
    probabilities /= probabilities.sum()
    trained, optimizer = accelerator.prepare(model, optimizer)

    def checkpoint(at_step: int, seconds: float) -> None:
        if accelerator.is_main_process:
            save_state(
                state_folder,
                at_step,
                accelerator.unwrap_model(trained),
                optimizer,
                generator,
                {
                    "config": config.resume_relevant(),
                    "data": fingerprints,
                    "rows": rows,
                    "train_seconds": seconds,
                    "interval": asdict(interval),
                },
            )
            if rows:
                write_curves(out, rows)
                write_domain_curves(out, rows, names)
        accelerator.wait_for_everyone()

    def train_step(at_step: int) -> None:
        nonlocal interval, temperature
        if at_step < warmup:
            temperature = warmup_schedule.temperature
            universal, goal_loss = goal_warmup_step(trained, optimizer, accelerator, domains, probabilities, generator, config, temperature)
            warmup_schedule.step()
            interval.add_goal_warmup(goal_loss, universal)
        else:
            temperature = schedule.temperature
            domain, loss, universal, aids = training_step(
                trained, optimizer, accelerator, domains, probabilities, generator, config, temperature
            )
            schedule.step()
            interval.add(domain.name, loss, universal, aids)

    def log(at_step: int) -> dict[str, str]:
        nonlocal interval
        row = interval.row(at_step, temperature, names)
        if validates_after(at_step, config):
            unwrapped = accelerator.unwrap_model(trained)
            losses = {d.name: validation_loss(unwrapped, d, config.validation_frames) for d in domains}
            row |= {f"validation_loss/{name}": value for name, value in losses.items()}
            scored = [v for v in losses.values() if v is not None]
            row["validation_loss"] = sum(scored) / len(scored) if scored else None
            trained.train()
        rows.append(row)
        interval = IntervalStats()
        shown = {"goal_loss": row["goal_loss"]} if row["train_loss"] is None else {"loss": row["train_loss"]}
        return {name: f"{value:.4f}" for name, value in shown.items()} | {"tau": f"{temperature:.2f}", "codes": row["batch_codes_used"]}

    trained.train()
    temperature = config.temperature_start
    session_started = time.perf_counter()
    step = run_steps(
        step,
        StepCadence(total_steps, config.log_every, config.checkpoint_every),
        train_step,
        log,
        lambda at_step: checkpoint(at_step, train_seconds + time.perf_counter() - session_started),
        description="pretraining",
        show_progress=progress and accelerator.is_main_process,
    )
    train_seconds += time.perf_counter() - session_started
    checkpoint(step, train_seconds)

    model = accelerator.unwrap_model(trained).cpu().eval()
    result = None
    if accelerator.is_main_process:
        result = finish_run(
            config, Path(config_path).resolve().parent, model, domains, rows, step, train_seconds, probabilities.tolist(), progress
        )
    accelerator.wait_for_everyone()
    return result


def finish_run(
    config: PretrainConfig,
    recipe_dir: Path,
    model: PretrainModel,
    domains: list[Domain],
    rows: list[dict],
    steps: int,
    train_seconds: float,
    probabilities: list[float],
    progress: bool = False,
) -> PretrainResult:
    """Extractor weights, one head checkpoint per domain, and the model card (its paths relative to the recipe)."""
    out = Path(config.out)
    extractor = model.extractor
    tensors = {key: value.detach().contiguous() for key, value in extractor.state_dict().items()}
    write_safetensors_atomic(tensors, out / model_card.EXTRACTOR_FILE)
    identity = extractor.identity()

    def metadata_of(domain: Domain, head: nn.Module) -> HeadMetadata:
        return HeadMetadata.for_head(
            head,
            robot=domain.config.arm,
            interface=domain.config.interface,
            action_names=domain.frames.action_names,
            normalization=domain.normalization,
            extractor=identity,
        )

    refinement = None
    if config.head_refinement is not None:
        refinement = refine_heads(model, domains, config.head_refinement, config.seed, out / STATE_DIR, metadata_of, progress)
    for domain in domains:
        save_head(out / RUN_HEADS, domain.name, model.heads[domain.name], metadata_of(domain, model.heads[domain.name]))

    codes = {d.name: model_card.hard_codes(extractor, d.frames, d.held_out_frames) for d in domains}
    usage = model_card.codebook_usage(np.concatenate(list(codes.values())))

    def last(key: str):
        return next((r[key] for r in reversed(rows) if r[key] is not None), None)

    loss = {d.name: {"train": last(f"train_loss/{d.name}"), "validation": last(f"validation_loss/{d.name}")} for d in domains}
    summaries = [d.summary(p, recipe_dir) for d, p in zip(domains, probabilities)]
    train_frames = sum(len(d.train_frames) for d in domains)
    card = {
        "name": extractor.name,
        "weights_sha256": identity.weights_sha256,
        "parameters": sum(p.numel() for p in extractor.parameters()),
        "data_mix": {
            "domains": summaries,
            "frames": sum(s["frames"] for s in summaries),
            "episodes": sum(s["episodes"] for s in summaries),
            "arms": sorted({s["arm"] for s in summaries}),
            "interfaces": sorted({s["interface"] for s in summaries}),
            "tasks": sorted({task for s in summaries for task in s["tasks"]}),
            "instructions": sorted({text for s in summaries for text in s["instructions"]}),
        },
        "training": {
            "steps": steps,
            "batch_size": config.batch_size,
            "samples": steps * config.batch_size,
            "epochs": (steps - config.goal_warmup_steps) * config.batch_size / max(train_frames, 1),
            "wall_seconds": round(train_seconds, 1),
            "seconds_per_step": train_seconds / max(steps, 1),
            "goal_warmup_steps": config.goal_warmup_steps,
            "temperature_start": config.temperature_start,
            "temperature_end": config.temperature_end,
        },
        "loss": loss,
        "codebook": {
            **usage.to_json(),
            "num_codes": NUM_CODES,
            "per_domain": {name: model_card.codebook_usage(c).to_json() for name, c in codes.items()},
        },
        "config": config.as_written(recipe_dir),
    }
    if model.object_head is not None:
        card["object_positions"] = {
            "weight": config.object_loss_weight,
            "train_loss": last("object_loss"),
            "held_out_error_px": object_position_errors(model, domains, config.model.image_size, config.validation_frames),
        }
    if model.goal_head is not None:
        card["goal_positions"] = {
            "weight": config.goal_loss_weight,
            "counterfactual_share": config.goal_counterfactual_share,
            "train_loss": last("goal_loss"),
            **goal_position_scores(model, domains, config.model.image_size, config.validation_frames),
        }
    if refinement is not None:
        card["head_refinement"] = refinement
    model_card.write_card(out, card)
    return PretrainResult(
        out=str(out),
        steps=steps,
        train_seconds=round(train_seconds, 3),
        frames=card["data_mix"]["frames"],
        loss=loss,
        codes_used=usage.codes_used,
        perplexity=round(usage.perplexity, 3),
    )
