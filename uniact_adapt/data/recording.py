"""Recording simulated episodes as a LeRobot v3.0 dataset that loads at every moment.

Features (one row per control tick; frame t is the observation before action t):

    observation.images.<camera>  video (H, W, 3), every recorded camera
    observation.state            measured arm joints (arms concatenated), then gripper openings
    observation.tcp_pose         per arm: TCP x, y, z, qx, qy, qz, qw in the arm's base frame
    observation.pixels.<camera>  where each arm's TCP and each task object is in that camera's image
                                 (x, y from -1 to 1, y down; then 1 for a filled slot, 0 for an
                                 empty one; `sim.env.Observation.pixels`), every recorded camera
    commanded.joints             the joint target in force after action t (after the safety envelope)
    commanded.gripper            the gripper opening commanded by action t, one per arm
    expert.joints, expert.gripper  only in datasets collected with DART noise: the expert's own
                                 command at tick t, which action t takes the command in force to
    action                       action t in the dataset's interface, names = interface.action_names

`meta/uniact.json` (`DatasetInfo`) records what LeRobot does not: the robot spec, interface, task,
variant, cameras, scene options, and per episode its seed and start joints; `meta/robot.urdf` is
a copy of the robot's URDF, so the dataset carries its own kinematics. The start joints are the
command in force before the first tick (the robot starts there, at rest); with the commanded
joints they rebuild the actions of any interface exactly (see `uniact_adapt.data.relabel`), and
with the seed they rebuild the scene (see `uniact_adapt.replay`).

Crash safety: LeRobot keeps parquet writers open and rewrites `info.json` while it records, so
a dataset folder is only loadable after `finalize()`. `DatasetWriter` therefore writes episodes
into a staging copy (`.<name>.staging`, beside the dataset: hard links to the files LeRobot
never rewrites once finalized, copies of the rest, new files for the new episodes) and, on
each commit, finalizes it and swaps it in. An interruption leaves the last committed dataset
untouched; `recover` (run by every writer) finishes an interrupted swap or drops the copy.

Reading datasets, these or any other LeRobot v3 dataset, is `uniact_adapt.data.reading`'s; here are
only the readers of `meta/uniact.json` (`read_info`, `open_dataset`), beside its writer.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.datasets import lerobot_dataset
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.utils import DEFAULT_FEATURES
from lerobot.utils.utils import SuppressProgressBars

from uniact_adapt.config import StrictModel, parse_model, write_text_atomic
from uniact_adapt.data.dataset_check import read_info_json
from uniact_adapt.data.features import CAMERA_KEY_PREFIX
from uniact_adapt.data.reading import VIDEO_BACKEND, open_local, read_features
from uniact_adapt.errors import UniactError
from uniact_adapt.interfaces import RobotInterface
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import RobotSpec
from uniact_adapt.robot.urdf import quiet_c_output
from uniact_adapt.sim.env import MAX_OBJECTS
from uniact_adapt.sim.scene import SceneConfig

INFO_FILE = "meta/uniact.json"
# Read by Pinocchio for kinematics only, so mesh files it may reference need not travel with it.
URDF_FILE = "meta/robot.urdf"
FORMAT_VERSION = 1
TCP_POSE_NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw"]
# The expert's own commands, recorded beside the executed ones in a DART collection.
EXPERT_COLUMNS = ("expert.joints", "expert.gripper")
# Paths that LeRobot writes once and never rewrites after finalize() (resuming opens new files):
# a staging copy hard-links them and copies everything else.
_WRITE_ONCE = ("data", "videos", "meta/episodes")


class EpisodeMeta(StrictModel):
    seed: int
    start_joints: list[float]
    success: bool


class DatasetInfo(StrictModel):
    """`meta/uniact.json`: what replay, relabel and resume need beyond LeRobot's metadata."""

    format_version: int = FORMAT_VERSION
    repo_id: str
    # The spec at recording time (its `urdf` field names the workspace's file; URDF_FILE is the copy).
    robot: RobotSpec
    interface: str
    task: str
    variant: str
    cameras: list[str]
    # Attempt k of a collection run uses seed + k; kept episodes list their own seed.
    seed: int
    scene: SceneConfig = SceneConfig()
    # Whether failed expert episodes are kept too (by default only successes are).
    keep_failures: bool = False
    # DART noise of the collection (see `uniact_adapt.collect`): when > 0 the actions are the
    # expert's (the expert.* columns), not the commands that were executed (commanded.*).
    dart_noise: float = 0.0
    episodes: list[EpisodeMeta] = []


@dataclass(frozen=True)
class EpisodeRecord:
    """One simulated episode as arrays (what a worker process sends back), T ticks."""

    seed: int
    instruction: str
    success: bool
    start_joints: np.ndarray  # (dof,)
    images: dict[str, np.ndarray]  # camera → (T, H, W, 3) uint8
    pixels: dict[str, np.ndarray]  # camera → (T, 3 * (arms + MAX_OBJECTS)): TCP and object image positions
    state: np.ndarray  # (T, dof + arms)
    tcp_pose: np.ndarray  # (T, 7 * arms)
    commanded_joints: np.ndarray  # (T, dof)
    commanded_gripper: np.ndarray  # (T, arms)
    action: np.ndarray  # (T, action_dim)
    # With DART noise: the expert's own commands, (T, dof) and (T, arms); None otherwise.
    expert_joints: np.ndarray | None = None
    expert_gripper: np.ndarray | None = None

    @property
    def length(self) -> int:
        return len(self.action)


def _per_arm(spec: RobotSpec, names: list[str]) -> list[str]:
    """Per-arm names, prefixed with the arm name on robots with several arms (as actions are)."""
    if len(spec.arms) == 1:
        return list(names)
    return [f"{arm.name}.{n}" for arm in spec.arms for n in names]


def _gripper_names(spec: RobotSpec) -> list[str]:
    return _per_arm(spec, ["gripper"])


TCP_SLOT = "tcp"


def pixel_names(tcp_slots: list[str]) -> list[str]:
    """Names of an `observation.pixels.<camera>` vector: x, y and present of each TCP slot, then of
    each of the MAX_OBJECTS object slots."""
    slots = tcp_slots + [f"object{i}" for i in range(MAX_OBJECTS)]
    return [f"{slot}.{field}" for slot in slots for field in ("x", "y", "present")]


def state_names(spec: RobotSpec) -> list[str]:
    """The proprio layout's names: arm joints, arms in spec order, then one gripper opening per arm."""
    return [j for arm in spec.arms for j in arm.joints] + _gripper_names(spec)


def dataset_features(spec: RobotSpec, interface: RobotInterface, cameras: list[str], expert: bool = False) -> dict:
    """The LeRobot feature dictionary of a recording; `expert`: with the expert.* columns (DART)."""
    joints = [j for arm in spec.arms for j in arm.joints]

    def vector(names: list[str]) -> dict:
        return {"dtype": "float32", "shape": (len(names),), "names": names}

    features = {
        CAMERA_KEY_PREFIX + name: {
            "dtype": "video",
            "shape": (spec.camera(name).height, spec.camera(name).width, 3),
            "names": ["height", "width", "channels"],
        }
        for name in cameras
    }
    features["observation.state"] = vector(state_names(spec))
    for name in cameras:
        features[f"observation.pixels.{name}"] = vector(pixel_names(_per_arm(spec, [TCP_SLOT])))
    features["observation.tcp_pose"] = vector(_per_arm(spec, TCP_POSE_NAMES))
    features["commanded.joints"] = vector(joints)
    features["commanded.gripper"] = vector(_gripper_names(spec))
    if expert:
        joints_column, gripper_column = EXPERT_COLUMNS
        features[joints_column] = vector(joints)
        features[gripper_column] = vector(_gripper_names(spec))
    features["action"] = vector(interface.action_names)
    return features


def lerobot_frames(record: EpisodeRecord) -> list[dict]:
    """The episode's rows as LeRobot `add_frame` dictionaries."""
    rows = []
    for t in range(record.length):
        row = {CAMERA_KEY_PREFIX + name: images[t] for name, images in record.images.items()}
        row["observation.state"] = record.state[t].astype(np.float32)
        row.update({f"observation.pixels.{name}": rows[t].astype(np.float32) for name, rows in record.pixels.items()})
        row["observation.tcp_pose"] = record.tcp_pose[t].astype(np.float32)
        row["commanded.joints"] = record.commanded_joints[t].astype(np.float32)
        row["commanded.gripper"] = record.commanded_gripper[t].astype(np.float32)
        if record.expert_joints is not None:
            row[EXPERT_COLUMNS[0]] = record.expert_joints[t].astype(np.float32)
            row[EXPERT_COLUMNS[1]] = record.expert_gripper[t].astype(np.float32)
        row["action"] = record.action[t].astype(np.float32)
        row["task"] = record.instruction
        rows.append(row)
    return rows


def fps_of(spec: RobotSpec) -> int:
    """LeRobot stores integer frame rates; one frame per control tick."""
    fps = round(spec.control_rate_hz)
    if abs(fps - spec.control_rate_hz) > 1e-9:
        raise UniactError(f"control_rate_hz {spec.control_rate_hz} is not a whole number: LeRobot datasets need an integer fps")
    return fps


def read_info(root: Path) -> DatasetInfo:
    """The uniact metadata of a dataset folder; a folder without it is refused."""
    root = Path(root)
    path = root / INFO_FILE
    read_info_json(root)
    if not path.is_file():
        raise UniactError(f"{root}: no {INFO_FILE}; this dataset was not recorded by `uniact-adapt collect`")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise UniactError(f"{path}: not valid JSON ({error.msg})") from None
    info = parse_model(DatasetInfo, data, str(path))
    if info.format_version > FORMAT_VERSION:
        raise UniactError(
            f"{path}: format version {info.format_version} is newer than this uniact-adapt reads ({FORMAT_VERSION}); upgrade it"
        )
    return info


def write_info(root: Path, info: DatasetInfo) -> None:
    write_text_atomic(Path(root) / INFO_FILE, json.dumps(info.model_dump(mode="json"), indent=2) + "\n")


def open_dataset(root: Path, **kwargs):
    """The dataset at `root`, recorded by `collect`."""
    return open_local(read_info(root).repo_id, root, **kwargs)


def dataset_kinematics(root: Path, info: DatasetInfo) -> RobotKinematics:
    """Kinematics of the robot that recorded the dataset, from the dataset alone."""
    return RobotKinematics(info.robot, Path(root) / URDF_FILE)


def _check_same_columns(root: Path, features: dict) -> None:
    """Refuse to append episodes whose columns differ from the dataset's (one recorded by another
    version of the toolkit, or with other options), before anything is simulated."""
    recorded = set(read_features(root)) - set(DEFAULT_FEATURES)
    missing, extra = sorted(set(features) - recorded), sorted(recorded - set(features))
    if missing or extra:
        parts = [f"this run records {', '.join(missing)}, which it lacks"] if missing else []
        parts += [f"it has {', '.join(extra)}, which this run does not record"] if extra else []
        raise UniactError(f"cannot resume {root}: its columns differ ({'; '.join(parts)}); collect into a new folder")


def _staging(root: Path) -> Path:
    return root.with_name(f".{root.name}.staging")


def _previous(root: Path) -> Path:
    return root.with_name(f".{root.name}.previous")


def recover(root: Path) -> None:
    """Finish or undo a commit that was interrupted. A `.previous` folder exists only while a
    complete staging copy is being swapped in, so it is finished; a lone staging copy is not."""
    root = Path(root)
    staging, previous = _staging(root), _previous(root)
    if previous.exists():
        if not root.exists():
            os.replace(staging, root)
        shutil.rmtree(previous)
    if staging.exists():
        shutil.rmtree(staging)


def _clone(root: Path, staging: Path) -> None:
    for path in sorted(root.rglob("*")):
        relative = path.relative_to(root)
        target = staging / relative
        if path.is_dir():
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        if any(relative.as_posix().startswith(prefix + "/") for prefix in _WRITE_ONCE):
            try:
                os.link(path, target)
                continue
            except OSError:  # a file system without hard links: copy instead
                pass
        shutil.copy2(path, target)


def _swap_in(staging: Path, root: Path) -> None:
    if not root.exists():
        os.replace(staging, root)
        return
    previous = _previous(root)
    os.replace(root, previous)
    os.replace(staging, root)
    shutil.rmtree(previous)


# Frames go straight to encoder threads instead of a PNG per frame that is read back for the
# statistics and again for the encoding: a quarter of a one-worker collection's time (25 s → 19 s for 6 episodes). The queue is unbounded
# (0) because lerobot drops a frame, with only a log line, when a bounded queue stays full.
_STREAMING = {"streaming_encoding": True, "encoder_queue_maxsize": 0}


@contextmanager
def _no_image_embedding(dataset: LeRobotDataset) -> Iterator[None]:
    """lerobot's save_episode passes every row of the episode through a `datasets` map that embeds
    image bytes, also when the dataset has no image feature: 0.4-0.7 s of writing each episode, for
    nothing, since our cameras are videos. Skipped only then, so what is written is the same."""
    if any(feature["dtype"] == "image" for feature in dataset.features.values()):
        yield
        return
    original = lerobot_dataset.embed_images
    lerobot_dataset.embed_images = lambda episode: episode
    try:
        yield
    finally:
        lerobot_dataset.embed_images = original


class DatasetWriter:
    """Appends episodes to a dataset folder: `add` writes into the staging copy, `commit` makes
    what was added durable and visible at once."""

    def __init__(self, root: Path, info: DatasetInfo, features: dict | None = None, urdf_path: Path | None = None):
        """Use `open`. Features and URDF are needed when the first commit creates the dataset."""
        self.root = Path(root)
        self.info = info
        self._features = features
        self._urdf_path = urdf_path
        self._staged: LeRobotDataset | None = None
        self._staged_episodes: list[EpisodeMeta] = []

    @classmethod
    def open(cls, root: Path, info: DatasetInfo, features: dict, urdf_path: Path, *, resume: bool) -> DatasetWriter:
        """A writer for a new dataset at `root` (nothing appears there before the first commit),
        or with `resume` for the dataset already there, whose own `info` then applies."""
        root = Path(root)
        recover(root)
        if not root.exists():
            fps_of(info.robot)
            return cls(root, info, features, urdf_path)
        if not resume:
            raise UniactError(f"{root} already exists; pass --resume to continue it, or choose another output folder")
        _check_same_columns(root, features)
        return cls(root, read_info(root))

    @property
    def episodes(self) -> int:
        """Episodes committed or added since."""
        return len(self.info.episodes) + len(self._staged_episodes)

    @property
    def uncommitted(self) -> int:
        return len(self._staged_episodes)

    def _open_staging(self) -> LeRobotDataset:
        staging = _staging(self.root)
        if staging.exists():
            shutil.rmtree(staging)
        if self.root.exists():
            _clone(self.root, staging)
            return open_local(self.info.repo_id, staging, **_STREAMING)
        dataset = LeRobotDataset.create(
            self.info.repo_id,
            fps=fps_of(self.info.robot),
            features=self._features,
            root=staging,
            robot_type=self.info.robot.name,
            use_videos=True,
            video_backend=VIDEO_BACKEND,
            **_STREAMING,
        )
        shutil.copyfile(self._urdf_path, staging / URDF_FILE)
        return dataset

    def add(self, record: EpisodeRecord) -> None:
        """Write one episode into the staging copy (encoded and with its statistics)."""
        # The AV1 encoder (C) and the datasets library (progress bars) print per episode.
        with quiet_c_output(), SuppressProgressBars():
            if self._staged is None:
                self._staged = self._open_staging()
            for row in lerobot_frames(record):
                self._staged.add_frame(row)
            with _no_image_embedding(self._staged):
                self._staged.save_episode()
        self._staged_episodes.append(EpisodeMeta(seed=record.seed, start_joints=record.start_joints.tolist(), success=record.success))

    def commit(self) -> None:
        """Finalize the staging copy and swap it in for the dataset folder."""
        if self._staged is None:
            return
        with quiet_c_output():
            self._staged.finalize()
        info = self.info.model_copy(update={"episodes": self.info.episodes + self._staged_episodes})
        staging = _staging(self.root)
        write_info(staging, info)
        _swap_in(staging, self.root)
        self.info, self._staged, self._staged_episodes = info, None, []

    def discard(self) -> None:
        """Drop what was added since the last commit."""
        if self._staged is not None:
            with quiet_c_output():
                self._staged.finalize()  # closes its open files
            self._staged, self._staged_episodes = None, []
        shutil.rmtree(_staging(self.root), ignore_errors=True)


def check_episode_layout(info: DatasetInfo, total_episodes: int, root: Path) -> None:
    """The uniact metadata describes exactly the dataset's episodes (refuse a dataset edited by
    other tools, whose episodes no longer match their seeds)."""
    if len(info.episodes) != total_episodes:
        raise UniactError(
            f"{root}: {INFO_FILE} lists {len(info.episodes)} episodes but the dataset has {total_episodes}; it was changed outside uniact-adapt"
        )
