"""Bad input gets one clear line naming the file and what is wrong: damaged datasets (never a
network request, whatever the environment), an unwritable `new-robot --out`, a gripper recorded on
another scale, an action of another size, an empty workspace file."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import write_demo_dataset

from uniact_adapt.errors import ConfigError, UniactError
from uniact_adapt.training.demos import open_demos
from uniact_adapt.workspace import load_workspace

AIRBOT_ACTIONS = [f"joint{i}" for i in range(1, 7)] + ["gripper"]
DATA_FILE = "data/chunk-000/file-000.parquet"
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"
VIDEO_FILE = "videos/observation.images.primary/chunk-000/file-000.mp4"


@pytest.fixture(scope="module")
def intact_dataset(tmp_path_factory) -> Path:
    """Two 6-frame episodes in the layout of the airbot workspace (both cameras, proprio)."""
    return write_demo_dataset(tmp_path_factory.mktemp("intact") / "demos", AIRBOT_ACTIONS, episodes=2, frames=6)


@pytest.fixture()
def dataset(intact_dataset, tmp_path) -> Path:
    """A copy of the intact dataset for a test to damage."""
    return Path(shutil.copytree(intact_dataset, tmp_path / "demos"))


@pytest.fixture()
def network_attempts(monkeypatch) -> list:
    """Every attempt to resolve or connect a socket, refused; HF_HUB_OFFLINE unset, as on a user's
    machine (huggingface_hub reads it at import, so its constant is reset too)."""
    import huggingface_hub.constants

    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", False)
    attempts = []

    def refuse(*args, **kwargs):
        attempts.append(args)
        raise OSError("network disabled by the test")

    monkeypatch.setattr(socket, "getaddrinfo", refuse)
    monkeypatch.setattr(socket.socket, "connect", refuse)
    return attempts


def truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def drop_info_key(root: Path, key: str) -> None:
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    del info[key]
    path.write_text(json.dumps(info))


DAMAGE = {
    "truncated data parquet": (lambda root: truncate(root / DATA_FILE), DATA_FILE, "not a readable parquet file"),
    "truncated episode metadata": (lambda root: truncate(root / EPISODES_FILE), EPISODES_FILE, "not a readable parquet file"),
    "truncated info.json": (lambda root: truncate(root / "meta/info.json"), "meta/info.json", "not valid JSON"),
    "info.json without fps": (lambda root: drop_info_key(root, "fps"), "meta/info.json", "no 'fps'"),
    "truncated video": (lambda root: truncate(root / VIDEO_FILE, 0.6), VIDEO_FILE, "s of video but episode 1 needs 0.60 s"),
    "deleted video": (lambda root: (root / VIDEO_FILE).unlink(), VIDEO_FILE, "missing (camera 'observation.images.primary'"),
    "deleted data file": (lambda root: (root / DATA_FILE).unlink(), "data", "no parquet files"),
    "truncated stats.json": (lambda root: truncate(root / "meta/stats.json"), "meta/stats.json", "not valid JSON"),
    "deleted tasks file": (lambda root: (root / "meta/tasks.parquet").unlink(), "meta/tasks.parquet", "missing"),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_damaged_dataset_is_one_line_naming_the_file_and_never_goes_online(dataset, airbot_workspace, network_attempts, damage):
    apply, file, words = DAMAGE[damage]
    apply(dataset)
    with pytest.raises(UniactError) as raised:
        open_demos(dataset, airbot_workspace)
    message = str(raised.value)
    assert message.startswith(f"{dataset / file}:") and words in message and "\n" not in message
    assert network_attempts == []


def test_pretraining_reads_a_broken_info_json_as_one_line(dataset, tmp_path):
    from uniact_adapt.pretraining.frames import open_frame_store

    truncate(dataset / "meta/info.json")
    with pytest.raises(UniactError, match=rf"^{dataset / 'meta/info.json'}: not valid JSON"):
        open_frame_store(dataset, tmp_path / "frames", 24, "observation.images.primary", "action", progress=False)


def test_intact_dataset_opens_offline_with_hf_hub_offline_unset(dataset, airbot_workspace, network_attempts):
    """The checks refuse nothing that is whole (the control for the test above)."""
    demos = open_demos(dataset, airbot_workspace)
    assert demos.num_frames == 12 and len(demos.episodes) == 2
    assert demos.episode_images(demos.episodes[1], "primary").shape == (6, 3, 32, 32)
    assert network_attempts == []


def test_lerobot_hub_fallback_is_refused_for_a_local_folder(dataset, network_attempts):
    """Should a missing file get past the checks, LeRobot's download fallback raises instead of going online."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from uniact_adapt.data.dataset_check import hub_fallback_refused

    (dataset / VIDEO_FILE).unlink()
    with pytest.raises(UniactError, match="would download the missing files"), hub_fallback_refused(dataset):
        LeRobotDataset("local/demos", root=dataset, video_backend="pyav")
    assert network_attempts == []


def test_new_robot_out_under_a_file_is_one_line_and_writes_nothing(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    result = subprocess.run(
        [sys.executable, "-m", "uniact_adapt_cli.main", "new-robot", "airbot", "--out", str(tmp_path / "file" / "ws")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 1
    assert (
        result.stderr.strip()
        == f"error: {tmp_path / 'file' / 'ws'}: cannot write the workspace ({tmp_path / 'file'} is a file, not a folder); choose another --out"
    )
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def set_gripper_range(workspace_root: Path, value) -> None:
    path = workspace_root / "features.yaml"
    features = yaml.safe_load(path.read_text())
    features["gripper_range"] = value
    path.write_text(yaml.safe_dump(features))


def test_gripper_recorded_as_percentage_is_refused_then_rescaled_by_gripper_range(tmp_path, airbot_workspace):
    def percent(episode, t, action):
        action[-1] *= 100.0
        return action

    root = write_demo_dataset(tmp_path / "percent", AIRBOT_ACTIONS, episodes=1, frames=4, action_fn=percent)
    with pytest.raises(UniactError, match=r"action 'action' gripper values go from 0 to 100.*gripper_range: \[CLOSED, OPEN\]") as raised:
        open_demos(root, airbot_workspace)
    assert str(airbot_workspace.root / "features.yaml") in str(raised.value)

    set_gripper_range(airbot_workspace.root, [0, 100])
    demos = open_demos(root, load_workspace(airbot_workspace.root))
    assert demos.actions[:, -1].tolist() == [1.0, 1.0, 0.0, 0.0]
    assert 0.0 < demos.proprio[:, -1].min() and demos.proprio[:, -1].max() < 0.01  # the state's gripper, mapped alike


def test_state_gripper_on_another_scale_is_refused(dataset, airbot_workspace):
    path = dataset / DATA_FILE
    table = pq.read_table(path)
    state = np.array(table["observation.state"].to_pylist())
    state[:, -1] *= 100.0
    column = table.schema.get_field_index("observation.state")
    table = table.set_column(column, table.schema.field(column), pa.array(state.tolist(), type=table.schema.field(column).type))
    pq.write_table(table, path)
    with pytest.raises(
        UniactError, match=r"state 'observation.state' gripper values go from .* outside the interface's 0 \(closed\) to 1 \(open\)"
    ):
        open_demos(dataset, airbot_workspace)


@pytest.mark.parametrize(
    "value, words",
    [
        ([1, 1], r"gripper_range: \[1, 1\] is not allowed: needs two different finite numbers: \[closed, open\]"),
        ([0, "inf"], r"gripper_range: \[0, 'inf'\] is not allowed: needs two different finite numbers"),
        ([0], r"gripper_range\[1\]: Field required"),
    ],
)
def test_gripper_range_is_validated_on_load(airbot_workspace, value, words):
    set_gripper_range(airbot_workspace.root, value)
    with pytest.raises(ConfigError, match=rf"features.yaml: {words}"):
        load_workspace(airbot_workspace.root)


def test_action_size_hint_for_a_foreign_dataset_does_not_suggest_relabel(tmp_path, airbot_workspace):
    """relabel needs a `collect` dataset; a foreign one is told how to map or record the layout, and
    which of the robot's interfaces has its size."""
    names = [f"a{i}" for i in range(10)]
    root = write_demo_dataset(tmp_path / "foreign", names, episodes=1, frames=2)
    with pytest.raises(UniactError) as raised:
        open_demos(root, airbot_workspace)
    message = str(raised.value)
    assert "relabel" not in message
    assert "has shape (10,) but interface abs_joint has 7 dims (joint1, joint2, joint3, joint4, joint5, joint6, gripper)" in message
    assert f"point `action:` in {airbot_workspace.root / 'features.yaml'}" in message
    assert f"if the dataset's actions are in abs_eef, set `interface:` in {airbot_workspace.root / 'robot.yaml'}" in message


def test_action_size_hint_for_a_collect_dataset_gives_the_relabel_command(tmp_path, airbot_workspace):
    root = write_demo_dataset(tmp_path / "ours", [f"a{i}" for i in range(10)], episodes=1, frames=2)
    (root / "meta" / "uniact.json").write_text("{}")  # what marks a `collect` recording
    with pytest.raises(UniactError, match=rf"`uniact-adapt relabel {root} --interface abs_joint --out NEW_FOLDER`"):
        open_demos(root, airbot_workspace)


@pytest.mark.parametrize("content", ["", "# only a comment\n"])
def test_empty_workspace_file_says_it_is_empty(airbot_workspace, content):
    (airbot_workspace.root / "robot.yaml").write_text(content)
    with pytest.raises(ConfigError) as raised:
        load_workspace(airbot_workspace.root)
    assert str(raised.value) == f"{airbot_workspace.root / 'robot.yaml'}: the file is empty (it holds no settings)"
