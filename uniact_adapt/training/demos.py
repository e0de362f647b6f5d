"""Demonstrations for head training: a LeRobot v3 dataset checked against a robot workspace.

Any LeRobot v3 dataset works: ours from `uniact-adapt collect`, or one recorded elsewhere, whose
keys the workspace's `features.yaml` names. Everything a head trains on, except images, is read
into memory here (actions, proprio, episode boundaries, instructions); images are decoded per
episode, in order, when the feature cache is built.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import torch

from uniact_adapt.errors import UniactError
from uniact_adapt.interfaces import RobotInterface
from uniact_adapt.workspace import FEATURES_FILE, HEAD_FILE, ROBOT_FILE, Workspace

@dataclass(frozen=True)
class Demos:
    root: Path
    dataset: object  # lerobot.datasets.lerobot_dataset.LeRobotDataset
    actions: np.ndarray  # (N, A) in the workspace interface
    proprio: np.ndarray | None  # (N, P) or None when the head does not use proprio
    episode_index: np.ndarray  # (N,)
    instructions: list[str]  # (N,)
    camera_keys: dict[str, str]  # camera name → dataset key, for the cameras the head uses
    fingerprint: str  # content hash of the dataset files

    @property
    def num_frames(self) -> int:
        return len(self.actions)

    @cached_property
    def episodes(self) -> list[np.ndarray]:
        """Frame indices of each episode, in dataset order."""
        return split_episodes_of(self.episode_index)

    def episode_images(self, frames: np.ndarray, camera: str) -> torch.Tensor:
        """(T, 3, H, W) float images in [0, 1] of one camera for consecutive frames of one episode."""
        key = self.camera_keys[camera]
        dataset = self.dataset
        episode = int(self.episode_index[frames[0]])
        if key not in dataset.meta.video_keys:  # an image feature stored in the parquet rows
            return torch.stack([dataset.hf_dataset[int(i)][key] for i in frames]).float()
        from lerobot.datasets.video_utils import decode_video_frames

        from uniact_adapt.data.recording import VIDEO_BACKEND

        meta = dataset.meta.episodes[episode]
        start = meta[f"videos/{key}/from_timestamp"]
        timestamps = [start + float(t) for t in dataset.hf_dataset.select(frames.tolist())["timestamp"]]
        video = dataset.root / dataset.meta.get_video_file_path(episode, key)
        return decode_video_frames(video, timestamps, dataset.tolerance_s, VIDEO_BACKEND)


def split_episodes_of(episode_index: np.ndarray) -> list[np.ndarray]:
    """Frame indices of each run of equal episode numbers, in order."""
    boundaries = np.flatnonzero(np.diff(episode_index)) + 1
    return np.split(np.arange(len(episode_index)), boundaries)


def image_bytes(images: torch.Tensor) -> torch.Tensor:
    """[0, 1] float images as the uint8 images the augmentation takes."""
    return (images * 255).round().to(torch.uint8)


def load_views(demos: Demos, cameras: list[str]) -> torch.Tensor:
    """Every frame of the given cameras as uint8 (N, V, 3, H, W), for training a backbone on images."""
    episodes = [
        torch.stack([image_bytes(demos.episode_images(frames, camera)) for camera in cameras], dim=1)
        for frames in demos.episodes
    ]
    return torch.cat(episodes)


def fingerprint_dataset(root: Path) -> str:
    """SHA-256 over every file of the dataset (meta, data, videos), so any edit invalidates caches."""
    digest = hashlib.sha256()
    for path in sorted(p for p in Path(root).rglob("*") if p.is_file() and not p.name.startswith(".")):
        digest.update(str(path.relative_to(root)).encode())
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def _feature(info: dict, key: str, root: Path, what: str, fix: str) -> dict:
    feature = info["features"].get(key)
    if feature is None:
        available = ", ".join(k for k in info["features"] if not k.endswith("index") and k not in ("timestamp",))
        raise UniactError(f"{root}: dataset has no {what} key {key!r} (keys: {available}); {fix}")
    return feature


def proprio_size(interface: RobotInterface) -> int:
    """Proprio layout of every robot: arm joint positions, then one gripper opening per arm."""
    spec = interface.spec
    return sum(arm.dof for arm in spec.arms) + len(spec.arms)


def check_action_feature(feature: dict, interface: RobotInterface, root: Path, key: str) -> None:
    """The dataset's action matches the interface in size and, when the dataset names them, names."""
    shape = tuple(feature.get("shape", ()))
    expected = interface.action_names
    if shape != (len(expected),):
        raise UniactError(
            f"{root}: action {key!r} has shape {shape} but interface {interface.name} has {len(expected)} dims "
            f"({', '.join(expected)}); relabel the dataset with `uniact-adapt relabel --interface {interface.name}`"
        )
    names = feature.get("names")
    if isinstance(names, dict):  # lerobot allows {"axes": [...]} style
        names = next(iter(names.values()), None)
    if isinstance(names, list) and names != expected:
        differing = [f"{i}: {got!r} != {want!r}" for i, (got, want) in enumerate(zip(names, expected)) if got != want]
        raise UniactError(f"{root}: action names differ from interface {interface.name} at {'; '.join(differing[:4])}")


def open_demos(root: Path, workspace: Workspace, interface: RobotInterface | None = None) -> Demos:
    """Open and check a dataset for training a head of this workspace."""
    root = Path(root)
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise UniactError(f"{root}: not a LeRobot v3 dataset (no meta/info.json)")
    info = json.loads(info_path.read_text())
    interface = interface or workspace.interface()
    mapping, head = workspace.features, workspace.head
    fix = f"edit {workspace.root / FEATURES_FILE}"

    check_action_feature(_feature(info, mapping.action, root, "action", fix), interface, root, mapping.action)
    cameras = head.cameras
    # A missing camera usually means the demos were recorded with fewer cameras than head.yaml reads.
    camera_fix = (f"the head reads {', '.join(cameras)} ({workspace.root / HEAD_FILE}): collect with `--cameras {','.join(cameras)}` "
                  f"or map the key in {workspace.root / FEATURES_FILE}")
    camera_keys = {}
    for camera in cameras:
        if camera not in mapping.cameras:
            raise UniactError(f"{workspace.root / FEATURES_FILE}: cameras: no dataset key for camera {camera!r} used by head.yaml")
        feature = _feature(info, mapping.cameras[camera], root, f"camera {camera!r}", camera_fix)
        if feature.get("dtype") not in ("video", "image"):
            raise UniactError(f"{root}: {mapping.cameras[camera]!r} is a {feature.get('dtype')} feature, not a camera")
        camera_keys[camera] = mapping.cameras[camera]
    if head.use_proprio:
        state = _feature(info, mapping.state, root, "state", fix)
        if tuple(state.get("shape", ())) != (proprio_size(interface),):
            raise UniactError(
                f"{root}: state {mapping.state!r} has shape {tuple(state.get('shape', ()))}, the {head.type.upper()} head of "
                f"{workspace.robot.name} ({len(workspace.robot.arms)} arm(s)) expects ({proprio_size(interface)},): "
                f"joint positions then gripper openings, arms in {ROBOT_FILE} order"
            )

    from uniact_adapt.data.recording import open_any_dataset, table_columns

    dataset = open_any_dataset(root)
    columns = table_columns(dataset, [mapping.action, "episode_index", "frame_index", "task_index", *([mapping.state] if head.use_proprio else [])])
    actions = np.asarray(columns[mapping.action], dtype=np.float64)
    episode_index = np.asarray(columns["episode_index"], dtype=np.int64)
    frame_index = np.asarray(columns["frame_index"], dtype=np.int64)
    bad = ~np.isfinite(actions).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise UniactError(f"{root}: action is NaN or inf in episode {episode_index[first]} frame {frame_index[first]} ({int(bad.sum())} frames)")
    proprio = np.asarray(columns[mapping.state], dtype=np.float64) if head.use_proprio else None
    if proprio is not None and not np.isfinite(proprio).all():
        first = int(np.flatnonzero(~np.isfinite(proprio).all(axis=1))[0])
        raise UniactError(f"{root}: state is NaN or inf in episode {episode_index[first]} frame {frame_index[first]}")
    task_names = dataset.meta.tasks.index.tolist()
    instructions = [task_names[int(t)] for t in columns["task_index"]]
    return Demos(
        root=root, dataset=dataset, actions=actions, proprio=proprio, episode_index=episode_index,
        instructions=instructions, camera_keys=camera_keys, fingerprint=fingerprint_dataset(root),
    )


def action_chunks(actions: np.ndarray, episode_index: np.ndarray, chunk_length: int) -> tuple[np.ndarray, np.ndarray]:
    """Targets (N, chunk, A) = each frame's action and the next chunk_length - 1 of its episode,
    and the mask (N, chunk) that is True past the episode end (targets there are zero)."""
    n = len(actions)
    offsets = np.arange(chunk_length)
    index = np.arange(n)[:, None] + offsets[None, :]
    past_end = (index >= n) | (episode_index[np.minimum(index, n - 1)] != episode_index[:, None])
    targets = actions[np.minimum(index, n - 1)]
    targets[past_end] = 0.0
    return targets, past_end
