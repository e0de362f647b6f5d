"""`uniact-adapt relabel`: a copy of a dataset whose actions are in another control interface.

The new actions are computed from the recorded commanded joints and gripper openings and each
episode's start joints (`RobotInterface.relabel`), with the kinematics the dataset carries, so
they are exact. In a dataset collected with DART noise each action takes the command that was
in force to the expert's own command (the expert.* columns), as `collect` recorded it. Only the
action column, its feature entry and its statistics change; videos and every other column are
copied byte for byte (re-encoding would change the images).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import datasets
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
from lerobot.datasets.compute_stats import aggregate_stats, compute_episode_stats
from lerobot.datasets.utils import get_hf_features_from_features, load_info, write_stats
from lerobot.datasets.utils import write_info as write_lerobot_info
from lerobot.utils.utils import SuppressProgressBars
from tqdm import tqdm

from uniact_adapt.data.reading import episode_columns, open_local
from uniact_adapt.data.recording import (
    EXPERT_COLUMNS,
    DatasetInfo,
    check_episode_layout,
    dataset_kinematics,
    open_dataset,
    read_info,
    recover,
    write_info,
)
from uniact_adapt.errors import UniactError
from uniact_adapt.interfaces import RobotInterface, interface_names
from uniact_adapt.robot.urdf import quiet_c_output

ACTION = "action"


@dataclass(frozen=True)
class RelabelReport:
    dataset: Path
    interface: str
    source_interface: str
    episodes: int
    frames: int

    def to_json(self) -> dict:
        return {
            "dataset": str(self.dataset),
            "interface": self.interface,
            "source_interface": self.source_interface,
            "episodes": self.episodes,
            "frames": self.frames,
        }


def relabel(source: Path, interface_name: str, out: Path, *, progress: bool = True) -> RelabelReport:
    source, out = Path(source), Path(out)
    info = read_info(source)
    interface = _interface(info, interface_name)
    recover(out)
    if out.exists():
        raise UniactError(f"{out} already exists; choose another --out")
    dataset = open_dataset(source)
    check_episode_layout(info, dataset.meta.total_episodes, source)
    kinematics = dataset_kinematics(source, info)
    dart = info.dart_noise > 0
    episodes = episode_columns(dataset, ["index", "commanded.joints", "commanded.gripper", *(EXPERT_COLUMNS if dart else ())])
    actions = np.zeros((dataset.meta.total_frames, interface.action_dim), dtype=np.float32)
    for columns, meta in tqdm(list(zip(episodes, info.episodes)), desc="relabel", unit="episode", disable=not progress):
        rows = columns["index"][:, 0]
        start = np.array(meta.start_joints)
        if dart:
            actions[rows] = expert_actions(interface, kinematics, columns, start)
        else:
            actions[rows] = interface.relabel(kinematics, columns["commanded.joints"], columns["commanded.gripper"], start)
    feature = {"dtype": "float32", "shape": (interface.action_dim,), "names": interface.action_names}

    staging = out.with_name(f".{out.name}.staging")
    shutil.rmtree(staging, ignore_errors=True)
    try:
        with SuppressProgressBars():
            shutil.copytree(source, staging)
            lerobot_info = load_info(staging)
            lerobot_info["features"][ACTION] = feature
            write_lerobot_info(lerobot_info, staging)
            _replace_actions(staging, lerobot_info["features"], actions)
            _replace_action_stats(staging, feature, actions, episodes, dataset.meta.stats)
            write_info(staging, info.model_copy(update={"interface": interface.name, "repo_id": f"uniact-adapt/{out.name}"}))
            with quiet_c_output():  # a dataset that does not load must not appear at `out`
                open_local(f"uniact-adapt/{out.name}", staging)
        os.replace(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return RelabelReport(out, interface.name, info.interface, len(episodes), len(actions))


def expert_actions(interface: RobotInterface, kinematics, columns: dict[str, np.ndarray], start: np.ndarray) -> np.ndarray:
    """A DART episode's actions in `interface`: each from the command that was in force (the start
    joints, then the last tick's commanded joints) to the expert's own command."""
    in_force = np.vstack([start[None], columns["commanded.joints"][:-1]])
    targets, grippers = (columns[key] for key in EXPERT_COLUMNS)
    return np.stack([interface.relabel(kinematics, targets[t : t + 1], grippers[t : t + 1], in_force[t])[0] for t in range(len(targets))])


def _interface(info: DatasetInfo, name: str) -> RobotInterface:
    try:
        return RobotInterface(name, info.robot)
    except KeyError:
        raise UniactError(f"unknown interface {name!r}; valid: {', '.join(interface_names())}") from None
    except ValueError as error:  # an interface for another number of arms
        raise UniactError(str(error)) from None


def _replace_actions(root: Path, features: dict, actions: np.ndarray) -> None:
    """Rewrite the action column of every data file, with the schema LeRobot derives from the features."""
    hf_features = get_hf_features_from_features(features)
    for path in sorted((root / "data").glob("*/*.parquet")):
        frame = pd.read_parquet(path)
        frame[ACTION] = list(actions[frame["index"].to_numpy()])
        table = datasets.Dataset.from_dict(frame.to_dict(orient="list"), features=hf_features).with_format("arrow")[:]
        pq.write_table(table, path, compression="snappy")


def _replace_action_stats(root: Path, feature: dict, actions: np.ndarray, episodes: list[dict], stats: dict) -> None:
    """Per-episode action statistics (in meta/episodes) and the dataset's (stats.json), as
    LeRobot computes them when recording."""
    per_episode = {}
    for columns in episodes:
        rows = columns["index"][:, 0]
        per_episode[int(rows[0])] = compute_episode_stats({ACTION: actions[rows]}, {ACTION: feature})
    for path in sorted((root / "meta" / "episodes").glob("*/*.parquet")):
        frame = pd.read_parquet(path)
        for name in [c for c in frame.columns if c.startswith(f"stats/{ACTION}/")]:
            statistic = name.rsplit("/", 1)[1]
            # As lists of Python numbers, like LeRobot writes them (float64 in parquet).
            frame[name] = [per_episode[start][ACTION][statistic].tolist() for start in frame["dataset_from_index"]]
        frame.to_parquet(path, index=False)
    write_stats({**stats, ACTION: aggregate_stats(list(per_episode.values()))[ACTION]}, root)
