"""`uniact-adapt replay`: execute a dataset's recorded actions in simulation and count successes.

Each episode's scene is rebuilt from its recorded seed (task, variant and scene options from
the dataset) with the robot at the recorded start joints; the actions then go through the
workspace's interface, exactly as a policy's would. So a high replay success rate says the
actions, the interface and the simulator agree, which is what a head trained on the dataset
relies on. The dataset's interface must be the workspace's: relabel it first otherwise. A
dataset collected with DART noise replays the commands that were executed (its actions are the
expert's corrections, which differ from them by the noise).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from uniact_adapt.data.reading import episode_columns
from uniact_adapt.data.recording import DatasetInfo, check_episode_layout, dataset_kinematics, open_dataset, read_info
from uniact_adapt.errors import UniactError
from uniact_adapt.robot.urdf import quiet_c_output
from uniact_adapt.sim.video import VideoWriter, tile
from uniact_adapt.workspace import Workspace


@dataclass(frozen=True)
class ReplayReport:
    dataset: Path
    interface: str
    episodes: int
    successes: int
    failed_episodes: list[int]
    seconds: float
    video: Path | None

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0

    def to_json(self) -> dict:
        return {
            "dataset": str(self.dataset),
            "interface": self.interface,
            "episodes": self.episodes,
            "successes": self.successes,
            "success_rate": round(self.success_rate, 4),
            "failed_episodes": self.failed_episodes,
            "seconds": round(self.seconds, 2),
            "video": str(self.video) if self.video else None,
        }


def check_dataset_matches(root: Path, info: DatasetInfo, workspace: Workspace) -> None:
    """The dataset was recorded on the workspace's robot, in the workspace's interface."""
    if info.robot.name != workspace.robot.name:
        raise UniactError(f"{root} was recorded on robot {info.robot.name!r}, workspace {workspace.root} is {workspace.robot.name!r}")
    if info.interface != workspace.robot.interface:
        raise UniactError(
            f"{root} holds {info.interface} actions but workspace {workspace.root} uses {workspace.robot.interface}; "
            f"convert it with `uniact-adapt relabel {root} --interface {workspace.robot.interface} --out NEW`"
        )


# The columns `executed_actions` reads.
EXECUTED_COLUMNS = ["action", "commanded.joints", "commanded.gripper"]


def executed_actions(info: DatasetInfo, interface, kinematics, columns: dict, meta) -> np.ndarray:
    """One episode's actions as they were executed, in the dataset's interface: the recorded ones,
    or with DART noise the commands in force (the recorded ones are the expert's corrections)."""
    if info.dart_noise == 0:
        return columns["action"]
    return interface.relabel(kinematics, columns["commanded.joints"], columns["commanded.gripper"], np.array(meta.start_joints))


def replay(
    dataset_root: Path,
    workspace: Workspace,
    *,
    episodes: int | None = None,
    video: Path | None = None,
    progress: bool = True,
) -> ReplayReport:
    """Replay the first `episodes` episodes (default all); render only when writing a video."""
    started = time.monotonic()
    if episodes is not None and episodes < 1:
        raise UniactError(f"--episodes must be at least 1, not {episodes}")
    root = Path(dataset_root)
    info = read_info(root)
    check_dataset_matches(root, info, workspace)
    with quiet_c_output():  # LeRobot and its video stack print banners
        dataset = open_dataset(root)
    check_episode_layout(info, dataset.meta.total_episodes, root)
    selected = list(zip(episode_columns(dataset, EXECUTED_COLUMNS), info.episodes))[:episodes]
    interface, kinematics = workspace.interface(), dataset_kinematics(root, info)
    env = workspace.sim_env(info.task, info.variant, cameras=info.cameras if video else [], scene_config=info.scene)
    video_writer = VideoWriter(video, workspace.robot.control_rate_hz) if video else None
    failed = []
    try:
        for index, (columns, meta) in enumerate(tqdm(selected, desc="replay", unit="episode", disable=not progress)):
            observation = env.reset(meta.seed, np.array(meta.start_joints))
            success = False
            for action in executed_actions(info, interface, kinematics, columns, meta):
                if video_writer:
                    video_writer.append(tile([observation.images[name] for name in info.cameras]))
                result = env.step(action)
                observation, success = result.observation, result.success
            if not success:
                failed.append(index)
    except BaseException:
        if video_writer:
            video_writer.abort()
        raise
    finally:
        env.close()
    if video_writer:
        video_writer.close()
    return ReplayReport(
        dataset=root,
        interface=info.interface,
        episodes=len(selected),
        successes=len(selected) - len(failed),
        failed_episodes=failed,
        seconds=time.monotonic() - started,
        video=video if video_writer and video_writer.frames else None,
    )
