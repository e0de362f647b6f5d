"""Frame stores: every frame of one camera of a dataset, decoded once, at the model's size.

Pretraining draws random batches from 200K frames for hours; decoding AV1 video for every sample
would cost more than the model. A frame store decodes each frame once, resizes it exactly as the
model resizes a camera image (`mini.resize_to_input`) and keeps it as uint8 in a memory-mapped
`.npy` array, so a random batch is a cheap array gather. It also holds what training needs per
frame: the action, the episode and the instruction. A backbone that reads more cameras gets one
store per camera.

A store is keyed by everything that decides its content (the dataset's content fingerprint, the
camera and action keys, the image size), so an edited dataset or another resolution gets a new
store. Layout: `<frame_dir>/<key>/` with `frames.npy` (N, 3, S, S), `arrays.safetensors` (actions,
episode_index, instruction_index) and `store.json`. It is built in `<key>.partial/` one episode
at a time, recording progress after each, so an interrupted build resumes where it stopped; the
folder is renamed to `<key>` only once complete. `DomainFrames` reads a domain's stores (one per
dataset, e.g. per task) as one.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.numpy import load_file, save_file

from uniact_adapt.config import write_text_atomic
from uniact_adapt.data.dataset_check import read_info_json
from uniact_adapt.data.reading import (
    LocalDataset,
    camera_feature,
    feature_of,
    fingerprint_dataset,
    read_features,
    read_local_dataset,
    split_episodes_of,
    vector_names,
)
from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.mini import resize_to_input

STORE_FORMAT = 1
FRAMES_FILE = "frames.npy"
ARRAYS_FILE = "arrays.safetensors"
META_FILE = "store.json"
PROGRESS_FILE = "progress.json"


@dataclass(frozen=True)
class FrameStore:
    folder: Path
    frames: np.ndarray  # (N, 3, S, S) uint8, memory-mapped read-only
    actions: np.ndarray  # (N, A) float64
    episode_index: np.ndarray  # (N,) int64, the dataset's episode ids
    instruction_index: np.ndarray  # (N,) int64 into `instructions`
    instructions: list[str]
    action_names: list[str]
    dataset_fingerprint: str

    @property
    def num_frames(self) -> int:
        return len(self.actions)

    @property
    def num_episodes(self) -> int:
        return len(np.unique(self.episode_index))


@dataclass(frozen=True)
class DomainFrames:
    """Several frame stores of one domain (e.g. one dataset per task) read as one: frames, episodes
    and instructions are numbered across the stores, in the order given."""

    stores: list[FrameStore]
    actions: np.ndarray  # (N, A)
    episode_index: np.ndarray  # (N,) numbered across the stores
    instruction_index: np.ndarray  # (N,) into `instructions`
    instructions: list[str]
    action_names: list[str]
    store_of: np.ndarray  # (N,) which store holds each frame
    row_in_store: np.ndarray  # (N,) the frame's row in its store
    # The stores of each other camera the backbone reads (one per dataset, rows aligned with `stores`).
    other_views: tuple[list[FrameStore], ...] = ()

    @classmethod
    def join(cls, stores: list[FrameStore], other_views: tuple[list[FrameStore], ...] = ()) -> DomainFrames:
        for store in stores[1:]:
            if store.action_names != stores[0].action_names:
                raise UniactError(
                    f"frame store {store.folder}: action names {store.action_names} differ from "
                    f"{stores[0].action_names} of the domain's first dataset"
                )
        for view in other_views:
            for store, primary in zip(view, stores, strict=True):
                if store.num_frames != primary.num_frames:
                    raise UniactError(
                        f"frame store {store.folder}: {store.num_frames} frames, but {primary.folder} of the "
                        f"same dataset has {primary.num_frames}"
                    )
        instructions = list(dict.fromkeys(text for store in stores for text in store.instructions))
        numbering = {text: i for i, text in enumerate(instructions)}
        episode_offsets = np.cumsum([0] + [store.num_episodes for store in stores[:-1]])
        return cls(
            stores=stores,
            actions=np.concatenate([store.actions for store in stores]),
            # Dense per store first: a store's episode ids need not start at 0 or be consecutive.
            episode_index=np.concatenate([np.unique(s.episode_index, return_inverse=True)[1] + o for s, o in zip(stores, episode_offsets)]),
            instruction_index=np.concatenate(
                [np.array([numbering[t] for t in s.instructions], dtype=np.int64)[s.instruction_index] for s in stores]
            ),
            instructions=instructions,
            action_names=stores[0].action_names,
            store_of=np.concatenate([np.full(s.num_frames, i, dtype=np.int64) for i, s in enumerate(stores)]),
            row_in_store=np.concatenate([np.arange(s.num_frames) for s in stores]),
            other_views=tuple(other_views),
        )

    @property
    def num_frames(self) -> int:
        return len(self.actions)

    @cached_property
    def episodes(self) -> list[np.ndarray]:
        """Frame indices of each episode."""
        return split_episodes_of(self.episode_index)

    def first_frames(self, episodes: np.ndarray, count: int = 1) -> np.ndarray:
        """Indices of the first `count` frames of each of these episodes (the arm still at home)."""
        return np.concatenate([self.episodes[e][:count] for e in episodes]) if len(episodes) else np.zeros(0, dtype=np.int64)

    def images(self, index: np.ndarray) -> torch.Tensor:
        """(B, 3, S, S) uint8 frames of the extractor's camera, in the order of `index`."""
        return self._gather(self.stores, index)

    def views(self, index: np.ndarray) -> torch.Tensor:
        """(B, V, 3, S, S) uint8 frames of the backbone's views: the extractor's camera, then the others."""
        return torch.stack([self.images(index), *(self._gather(view, index) for view in self.other_views)], dim=1)

    def _gather(self, stores: list[FrameStore], index: np.ndarray) -> torch.Tensor:
        index = np.asarray(index)
        first = stores[0].frames
        images = np.empty((len(index), *first.shape[1:]), dtype=first.dtype)
        for position in np.unique(self.store_of[index]):
            chosen = self.store_of[index] == position
            images[chosen] = stores[position].frames[self.row_in_store[index[chosen]]]
        return torch.from_numpy(images)

    def instructions_of(self, index: np.ndarray) -> list[str]:
        return [self.instructions[i] for i in self.instruction_index[np.asarray(index)]]


def read_dataset(root: Path, camera_key: str, action_key: str) -> tuple[LocalDataset, list[str]]:
    """A LeRobot v3 dataset read with its actions (`vectors[action_key]`), and their names."""
    features = read_features(root)
    camera_feature(features, camera_key, root, "camera")
    action_names = vector_names(feature_of(features, action_key, root, "action"), action_key)
    return read_local_dataset(root, {action_key: "action"}), action_names


def read_frame_vectors(root: Path, key: str) -> tuple[np.ndarray, list[str]]:
    """(N, D) float64 values of a vector feature (proprio, object pixels) for every frame, in
    dataset order (a frame store's row order), and its names. Read from the dataset's tables, not
    its videos, so a store need not be rebuilt for it."""
    names = vector_names(feature_of(read_features(root), key, root), key)
    return read_local_dataset(root, {key: key}).vectors[key], names


def store_key(fingerprint: str, camera_key: str, action_key: str, image_size: int) -> tuple[str, dict]:
    description = {
        "format": STORE_FORMAT,
        "dataset_fingerprint": fingerprint,
        "camera_key": camera_key,
        "action_key": action_key,
        "image_size": image_size,
    }
    return hashlib.sha256(json.dumps(description, sort_keys=True).encode()).hexdigest()[:32], description


def open_frame_store(
    dataset: Path, frame_dir: Path, image_size: int, camera_key: str, action_key: str, progress: bool = True
) -> FrameStore:
    """The dataset's frame store, building (or finishing) it first if needed."""
    read_info_json(dataset)  # a folder that is no dataset is refused before its files are hashed
    key, description = store_key(fingerprint_dataset(dataset), camera_key, action_key, image_size)
    folder = Path(frame_dir) / key
    if not (folder / META_FILE).is_file():
        _build(Path(dataset), folder, description, progress)
    return _load(folder, description)


def _build(dataset: Path, folder: Path, description: dict, progress: bool) -> None:
    from tqdm.auto import tqdm

    source, action_names = read_dataset(dataset, description["camera_key"], description["action_key"])
    size = description["image_size"]
    partial = folder.with_name(folder.name + ".partial")
    done = _episodes_done(partial, description)
    shape = (source.num_frames, 3, size, size)
    if done == 0:
        shutil.rmtree(partial, ignore_errors=True)
        partial.mkdir(parents=True)
        frames = np.lib.format.open_memmap(partial / FRAMES_FILE, mode="w+", dtype=np.uint8, shape=shape)
    else:
        frames = np.load(partial / FRAMES_FILE, mmap_mode="r+")
    episodes = source.episodes
    bar = tqdm(
        total=source.num_frames,
        initial=sum(len(e) for e in episodes[:done]),
        unit="frame",
        desc=f"decoding {dataset.parent.name}/{dataset.name}",
        disable=not progress,
    )
    for position in range(done, len(episodes)):
        index = episodes[position]
        images = resize_to_input(source.episode_images(index, description["camera_key"]), size)
        frames[index[0] : index[-1] + 1] = (images * 255).round().clamp(0, 255).to(torch.uint8).numpy()
        # Frames reach the file before the progress that counts them: a kill never skips an episode.
        frames.flush()
        write_text_atomic(partial / PROGRESS_FILE, json.dumps({"description": description, "episodes_done": position + 1}))
        bar.update(len(index))
    bar.close()
    del frames

    numbering = {text: i for i, text in enumerate(dict.fromkeys(source.instructions))}
    instruction_index = np.array([numbering[text] for text in source.instructions], dtype=np.int64)
    actions = source.vectors[description["action_key"]]
    save_file(
        {"actions": actions, "episode_index": source.episode_index, "instruction_index": instruction_index}, str(partial / ARRAYS_FILE)
    )
    meta = {
        **description,
        "dataset": str(dataset),
        "frames": source.num_frames,
        "episodes": len(episodes),
        "instructions": list(numbering),
        "action_names": action_names,
    }
    write_text_atomic(partial / META_FILE, json.dumps(meta, indent=2) + "\n")
    (partial / PROGRESS_FILE).unlink()
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(partial, folder)


def _episodes_done(partial: Path, description: dict) -> int:
    """Episodes an interrupted build of this store already wrote (0: start over)."""
    try:
        state = json.loads((partial / PROGRESS_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return 0
    return state["episodes_done"] if state.get("description") == description and (partial / FRAMES_FILE).is_file() else 0


def _load(folder: Path, description: dict) -> FrameStore:
    damaged = f"frame store {folder} is damaged; delete the folder to rebuild it"
    try:
        meta = json.loads((folder / META_FILE).read_text())
        arrays = load_file(str(folder / ARRAYS_FILE))
        frames = np.load(folder / FRAMES_FILE, mmap_mode="r")
    except (OSError, ValueError, SafetensorError):
        raise UniactError(damaged) from None
    size = description["image_size"]
    if (
        {k: meta.get(k) for k in description} != description
        or frames.shape != (meta["frames"], 3, size, size)
        or any(len(arrays[k]) != meta["frames"] for k in ("actions", "episode_index", "instruction_index"))
    ):
        raise UniactError(damaged)
    return FrameStore(
        folder=folder,
        frames=frames,
        actions=arrays["actions"],
        episode_index=arrays["episode_index"],
        instruction_index=arrays["instruction_index"],
        instructions=meta["instructions"],
        action_names=meta["action_names"],
        dataset_fingerprint=meta["dataset_fingerprint"],
    )
