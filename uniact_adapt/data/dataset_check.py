"""Checks that a local LeRobot v3 dataset folder is complete and readable, before LeRobot opens it.

LeRobot takes a missing file in a local folder for a partial download and fetches it from the
Hugging Face Hub (for `local/<folder>`: a network request, then a traceback), and a damaged file
gives a traceback from deep inside pyarrow or PyAV, or only later, mid-training. Every dataset
this toolkit reads is local, so `check_local_dataset` reads what LeRobot will read first and
raises one UniactError naming the file and what is wrong, and `hub_fallback_refused` turns any
download LeRobot still attempts into such an error.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from uniact_adapt.errors import UniactError

INFO_JSON = "meta/info.json"
TASKS_FILE = "meta/tasks.parquet"
SUBTASKS_FILE = "meta/subtasks.parquet"
STATS_FILE = "meta/stats.json"
EPISODES_DIR = "meta/episodes"
DATA_DIR = "data"
# The meta/info.json keys LeRobot reads when it opens a dataset, with their JSON types.
REQUIRED_INFO_KEYS = {
    "codebase_version": str,
    "fps": (int, float),
    "features": dict,
    "total_episodes": int,
    "total_frames": int,
    "data_path": str,
}
READS_VERSION = "v3"
DAMAGED = "damaged or truncated: restore it from a backup or record the dataset again"


def read_info_json(root: Path) -> dict:
    """The dataset's meta/info.json, checked for the keys and types LeRobot relies on."""
    path = Path(root) / INFO_JSON
    if not path.is_file():
        raise UniactError(f"{root}: not a LeRobot v3 dataset (no {INFO_JSON})")
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise UniactError(f"{path}: not valid JSON ({error}); the file is {DAMAGED}") from None
    if not isinstance(info, dict):
        raise UniactError(f"{path}: holds a {type(info).__name__}, not a JSON object; the file is {DAMAGED}")
    for key, kind in REQUIRED_INFO_KEYS.items():
        if key not in info:
            raise UniactError(f"{path}: no {key!r} (a LeRobot v3 info.json has {', '.join(REQUIRED_INFO_KEYS)})")
        if not isinstance(info[key], kind) or isinstance(info[key], bool):
            raise UniactError(f"{path}: {key}: {info[key]!r} is not a {getattr(kind, '__name__', 'number')}")
    if info["fps"] <= 0:
        raise UniactError(f"{path}: fps: {info['fps']!r} is not a positive frame rate")
    if not info["codebase_version"].startswith(READS_VERSION + "."):
        raise UniactError(
            f"{path}: codebase_version {info['codebase_version']!r}: this toolkit reads LeRobot {READS_VERSION} datasets "
            "(convert an older one with `python -m lerobot.datasets.v30.convert_dataset_v21_to_v30`)"
        )
    for key, feature in info["features"].items():
        if not isinstance(feature, dict) or "dtype" not in feature or not isinstance(feature.get("shape"), list):
            raise UniactError(f"{path}: features.{key}: needs a 'dtype' and a 'shape' list, got {feature!r}")
    if video_keys(info) and not isinstance(info.get("video_path"), str):
        raise UniactError(f"{path}: no 'video_path' although features {', '.join(video_keys(info))} are videos")
    return info


def video_keys(info: dict) -> list[str]:
    return [key for key, feature in info["features"].items() if feature["dtype"] == "video"]


def _parquet_rows(path: Path) -> int:
    """Rows of a parquet file, from its footer (a truncated file has none)."""
    try:
        return pq.read_metadata(path).num_rows
    except (OSError, pa.ArrowException) as error:
        raise UniactError(f"{path}: not a readable parquet file ({error}); it is {DAMAGED}") from None


def _parquet_files(root: Path, folder: str) -> list[Path]:
    paths = sorted((Path(root) / folder).glob("*/*.parquet"))
    if not paths:
        raise UniactError(f"{Path(root) / folder}: no parquet files; the dataset is incomplete")
    return paths


def _episode_rows(root: Path, info: dict) -> list[dict]:
    """The episode metadata (file indices and time spans) LeRobot looks data and videos up by."""
    columns = ["episode_index", "data/chunk_index", "data/file_index"]
    for key in video_keys(info):
        columns += [f"videos/{key}/chunk_index", f"videos/{key}/file_index", f"videos/{key}/to_timestamp"]
    rows = []
    for path in _parquet_files(root, EPISODES_DIR):
        _parquet_rows(path)
        schema = pq.read_schema(path)
        missing = [c for c in columns if c not in schema.names]
        if missing:
            raise UniactError(f"{path}: no column {missing[0]!r}; the episode metadata is {DAMAGED}")
        try:
            rows += pq.read_table(path, columns=columns).to_pylist()
        except (OSError, pa.ArrowException) as error:
            raise UniactError(f"{path}: not a readable parquet file ({error}); it is {DAMAGED}") from None
    return rows


def _video_end(path: Path, fps: float) -> float:
    """Seconds of video the file really holds: the end of its last frame that demuxes (a
    truncated file keeps its header, so its stated duration says nothing)."""
    import av

    try:
        with av.logging.Capture(), av.open(str(path)) as container:  # Capture: PyAV would log the damage too
            stream = container.streams.video[0]
            starts = [packet.pts * stream.time_base for packet in container.demux(stream) if packet.pts is not None]
    except (av.FFmpegError, IndexError) as error:
        raise UniactError(f"{path}: not a readable video ({error}); it is {DAMAGED}") from None
    return float(max(starts)) + 1.0 / fps if starts else 0.0


def check_local_dataset(root: Path) -> None:
    """Check every file LeRobot reads when opening the dataset at `root`.

    Raises a UniactError naming the file for a broken info.json or stats.json, an unreadable
    parquet file, a data or video file that an episode needs but is missing, or a video shorter
    than its episodes.
    """
    root = Path(root)
    info = read_info_json(root)
    info_path = root / INFO_JSON
    if not (root / TASKS_FILE).is_file():
        raise UniactError(f"{root / TASKS_FILE}: missing; the dataset is incomplete")
    _parquet_rows(root / TASKS_FILE)
    if (root / SUBTASKS_FILE).exists():
        _parquet_rows(root / SUBTASKS_FILE)
    if (root / STATS_FILE).exists():  # optional, but read when present
        try:
            json.loads((root / STATS_FILE).read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise UniactError(f"{root / STATS_FILE}: not valid JSON ({error}); the file is {DAMAGED}") from None
    episodes = _episode_rows(root, info)
    if sorted(e["episode_index"] for e in episodes) != list(range(info["total_episodes"])):
        raise UniactError(
            f"{root / EPISODES_DIR}: lists {len(episodes)} episodes but {info_path} says total_episodes {info['total_episodes']}; "
            f"the dataset is incomplete or {DAMAGED}"
        )
    frames = sum(_parquet_rows(path) for path in _parquet_files(root, DATA_DIR))
    if frames != info["total_frames"]:
        raise UniactError(
            f"{root / DATA_DIR}: holds {frames} frames but {info_path} says total_frames {info['total_frames']}; "
            f"a data file is missing or {DAMAGED}"
        )
    for episode in episodes:
        path = root / info["data_path"].format(chunk_index=episode["data/chunk_index"], file_index=episode["data/file_index"])
        if not path.is_file():
            raise UniactError(f"{path}: missing (episode {episode['episode_index']} is stored there)")
    for key in video_keys(info):
        needed: dict[Path, tuple[float, int]] = {}  # video file → (latest end an episode needs, that episode)
        for episode in episodes:
            path = root / info["video_path"].format(
                video_key=key, chunk_index=episode[f"videos/{key}/chunk_index"], file_index=episode[f"videos/{key}/file_index"]
            )
            end = float(episode[f"videos/{key}/to_timestamp"])
            if end >= needed.get(path, (-1.0, 0))[0]:
                needed[path] = (end, episode["episode_index"])
        for path, (end, episode_index) in needed.items():
            if not path.is_file():
                raise UniactError(f"{path}: missing (camera {key!r} of episode {episode_index} is stored there)")
            # Half a frame of slack: timestamps are multiples of 1/fps, rounded to the stream's time base.
            held = _video_end(path, info["fps"])
            if held < end - 0.5 / info["fps"]:
                raise UniactError(f"{path}: holds {held:.2f} s of video but episode {episode_index} needs {end:.2f} s; it is {DAMAGED}")


@contextmanager
def hub_fallback_refused(root: Path) -> Iterator[None]:
    """While LeRobot opens the local dataset at `root`, make its Hub fallback (version lookup and
    download, which it runs when a file seems missing) raise a UniactError instead of going online."""
    import lerobot.datasets.lerobot_dataset as lerobot_dataset

    def refuse(*args, **kwargs):
        raise UniactError(
            f"{root}: incomplete dataset: LeRobot would download the missing files from the Hugging Face Hub; "
            "restore the folder or record it again"
        )

    saved = lerobot_dataset.get_safe_version, lerobot_dataset.snapshot_download
    lerobot_dataset.get_safe_version = lerobot_dataset.snapshot_download = refuse
    try:
        yield
    finally:
        lerobot_dataset.get_safe_version, lerobot_dataset.snapshot_download = saved
