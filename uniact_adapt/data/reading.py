"""Reading LeRobot v3 datasets, ours from `collect` or one recorded elsewhere, always from the local
folder (never the Hugging Face Hub).

Head training (`training.demos`) and pretraining (`pretraining.frames`) both read through
`read_local_dataset`: the dataset checked file by file and opened, then in one read of its table
each frame's episode, instruction and the vector features asked for (actions, proprio, ...),
checked finite; camera images are decoded per episode, when asked for. `feature_of` and
`camera_feature` look a key up in `meta/info.json` first, so a wrong key is refused before the
dataset is opened. Writing is `recording`'s.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from uniact_adapt.data.dataset_check import check_local_dataset, hub_fallback_refused, read_info_json
from uniact_adapt.errors import UniactError

if TYPE_CHECKING:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

# Decoding backend for reading: torchcodec breaks in DataLoader workers forked after the parent
# decoded a frame; PyAV does not.
VIDEO_BACKEND = "pyav"
# LeRobot decodes "pyav" videos through torchvision, which warns on every dataset opened that its
# video API is deprecated: noise the user cannot act on, burying the progress bars and results.
warnings.filterwarnings(
    "ignore", message="The video decoding and encoding capabilities of torchvision are deprecated", category=UserWarning
)
CAMERA_DTYPES = ("video", "image")


def open_local(repo_id: str, root: Path, **kwargs) -> LeRobotDataset:
    """The LeRobot dataset in the local folder `root`, checked file by file first; never goes to the hub."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # lerobot is slow to import: only when a dataset opens

    check_local_dataset(root)
    with hub_fallback_refused(root):
        return LeRobotDataset(repo_id, root=Path(root), video_backend=VIDEO_BACKEND, **kwargs)


def open_any_dataset(root: Path) -> LeRobotDataset:
    """Any LeRobot dataset at `root` (ours or a user's, with or without our info file)."""
    return open_local(f"local/{Path(root).name}", root)


def read_features(root: Path) -> dict:
    """The features of the dataset's meta/info.json (refusing a folder that is no LeRobot v3 dataset)."""
    return read_info_json(root)["features"]


def feature_of(features: dict, key: str, root: Path, what: str = "", fix: str = "") -> dict:
    """The feature `key`, or an error listing the dataset's keys; `what` says what the key is for,
    `fix` how to point it elsewhere."""
    if key in features:
        return features[key]
    available = ", ".join(k for k in features if not k.endswith("index") and k != "timestamp")
    role = f"{what} " if what else ""
    raise UniactError(f"{root}: dataset has no {role}key {key!r} (keys: {available})" + (f"; {fix}" if fix else ""))


def camera_feature(features: dict, key: str, root: Path, what: str, fix: str = "") -> dict:
    """The feature `key`, which must hold camera images (a video, or images in the table)."""
    feature = feature_of(features, key, root, what, fix)
    if feature.get("dtype") not in CAMERA_DTYPES:
        raise UniactError(f"{root}: {key!r} is a {feature.get('dtype')} feature, not a camera")
    return feature


def listed_names(feature: dict) -> list | None:
    """The names a feature lists for its entries, if it lists any."""
    names = feature.get("names")
    if isinstance(names, dict):  # lerobot allows {"axes": [...]} style
        names = next(iter(names.values()), None)
    return names if isinstance(names, list) else None


def vector_names(feature: dict, key: str) -> list[str]:
    """A name per entry of a vector feature: the ones it lists, or `<key>0`, `<key>1`, ... where it
    lists none or not one per entry."""
    width = int(np.prod(feature.get("shape", (0,))))
    names = listed_names(feature)
    return list(names) if names is not None and len(names) == width else [f"{key}{i}" for i in range(width)]


def table_columns(dataset: LeRobotDataset, keys: list[str]) -> dict[str, np.ndarray]:
    """The named non-video columns of every frame, in one read of the table (iterating a column
    formats it row by row: about 100 times slower on 13K frames)."""
    return dataset.hf_dataset.select_columns(list(dict.fromkeys(keys))).with_format("numpy")[:]


def as_rows(column: np.ndarray) -> np.ndarray:
    """A column as (frames, width): LeRobot stores one-element vectors as scalars."""
    return column.reshape(len(column), -1)


def episode_columns(dataset: LeRobotDataset, keys: list[str]) -> list[dict[str, np.ndarray]]:
    """Per episode, the named non-video columns as (T, width) arrays (videos are not decoded)."""
    table = table_columns(dataset, keys)
    return [
        {key: as_rows(table[key][start:stop]) for key in keys}
        for start, stop in zip(dataset.meta.episodes["dataset_from_index"], dataset.meta.episodes["dataset_to_index"])
    ]


def split_episodes_of(episode_index: np.ndarray) -> list[np.ndarray]:
    """Frame indices of each run of equal episode numbers, in order."""
    boundaries = np.flatnonzero(np.diff(episode_index)) + 1
    return np.split(np.arange(len(episode_index)), boundaries)


def fingerprint_dataset(root: Path) -> str:
    """SHA-256 over every file of the dataset (meta, data, videos), so any edit invalidates caches."""
    digest = hashlib.sha256()
    for path in sorted(p for p in Path(root).rglob("*") if p.is_file() and not p.name.startswith(".")):
        digest.update(str(path.relative_to(root)).encode())
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


@dataclass(frozen=True)
class LocalDataset:
    """A local dataset opened for reading: per frame, in dataset order, its episode, its
    instruction and the vector features read, in memory; camera images decoded on demand."""

    lerobot: LeRobotDataset
    episode_index: np.ndarray  # (N,) int64
    task_index: np.ndarray  # (N,) into the dataset's tasks
    vectors: dict[str, np.ndarray]  # feature key → (N, width) float64, every value finite

    @property
    def num_frames(self) -> int:
        return len(self.episode_index)

    @cached_property
    def episodes(self) -> list[np.ndarray]:
        """Frame indices of each episode, in dataset order."""
        return split_episodes_of(self.episode_index)

    @cached_property
    def instructions(self) -> list[str]:
        """Each frame's instruction (its task string)."""
        task_names = self.lerobot.meta.tasks.index.tolist()
        return [task_names[int(t)] for t in self.task_index]

    @cached_property
    def timestamps(self) -> np.ndarray:
        """(N,) each frame's timestamp in its episode, in seconds (read once: per-episode reads of the
        table were a fifth of loading a dataset's images)."""
        return np.asarray(table_columns(self.lerobot, ["timestamp"])["timestamp"], dtype=np.float64)

    def episode_images(self, frames: np.ndarray, key: str) -> torch.Tensor:
        """(T, 3, H, W) float images in [0, 1] of camera feature `key` for consecutive frames of one episode."""
        dataset = self.lerobot
        if key not in dataset.meta.video_keys:  # an image feature stored in the parquet rows
            return torch.stack([dataset.hf_dataset[int(i)][key] for i in frames]).float()
        from lerobot.datasets.video_utils import decode_video_frames

        episode = int(self.episode_index[frames[0]])
        start = dataset.meta.episodes[episode][f"videos/{key}/from_timestamp"]
        timestamps = (start + self.timestamps[frames]).tolist()
        video = dataset.root / dataset.meta.get_video_file_path(episode, key)
        return decode_video_frames(video, timestamps, dataset.tolerance_s, VIDEO_BACKEND)


def read_local_dataset(root: Path, vectors: dict[str, str]) -> LocalDataset:
    """Open the dataset at `root` and read every frame's episode and task and the vector features
    `vectors` names (feature key → what errors call it, e.g. "action"), refusing NaN or inf."""
    dataset = open_any_dataset(root)
    columns = table_columns(dataset, [*vectors, "episode_index", "frame_index", "task_index"])
    episode_index = np.asarray(columns["episode_index"], dtype=np.int64)
    values = {key: as_rows(np.asarray(columns[key], dtype=np.float64)) for key in vectors}
    for key, what in vectors.items():
        bad = ~np.isfinite(values[key]).all(axis=1)
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            frame = int(columns["frame_index"][first])
            raise UniactError(f"{root}: {what} is NaN or inf in episode {episode_index[first]} frame {frame} ({int(bad.sum())} frames)")
    return LocalDataset(lerobot=dataset, episode_index=episode_index, task_index=columns["task_index"], vectors=values)
