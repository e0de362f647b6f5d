"""An exported policy speaks the robot's units and order where features.yaml maps them: trained on
a follower-like dataset (joints in degrees in reverse order, the gripper 0-100), it reads
`observation.state` and writes its joint command as that follower does; with `gripper_range`
alone only the gripper converts; a mapping the command cannot be written back in is refused."""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest
import torch
import yaml
from conftest import as_follower, follower_like_dataset, from_follower, lerobot_policy, map_follower_like
from typer.testing import CliRunner

from uniact_adapt.data.features import DEGREES, FeatureMapping
from uniact_adapt.interfaces import InterfaceExecutor
from uniact_adapt.policy import Policy
from uniact_adapt.scaffold import new_robot
from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt.workspace import FEATURES_FILE, load_workspace
from uniact_adapt_cli import model_commands  # noqa: F401  (registers the commands on `app`)
from uniact_adapt_cli.app import app
from uniact_adapt_cli.main import main as cli_main

INSTRUCTION = "stack the small cube on the cuboid"


def export(workspace, heads, out):
    result = CliRunner().invoke(app, ["export", str(workspace.root), "--head", str(heads), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def follower(random_extractor, tmp_path_factory):
    """A head trained a few steps on the follower-like dataset through features.yaml's mapping, exported with the CLI."""
    root = tmp_path_factory.mktemp("units")
    workspace, episodes, theirs, joints = follower_like_dataset(root)
    mapped = map_follower_like(workspace, joints)
    train_head(mapped, theirs, root / "heads", random_extractor, TrainConfig(steps=5, batch_size=8), progress=False)
    names = [f"{joint}.pos" for joint in reversed(joints)] + ["gripper.pos"]
    return mapped, episodes, root / "heads", export(mapped, root / "heads", root / "exported"), names


def frame(images: dict, state: np.ndarray) -> dict:
    """An observation as LeRobot's record loop hands it over: float images in [0, 1], channels first."""
    return {
        **{key: torch.as_tensor(image).permute(2, 0, 1).float() / 255 for key, image in images.items()},
        "observation.state": torch.as_tensor(state, dtype=torch.float32),
        "task": INSTRUCTION,
    }


def random_images(workspace, rng) -> dict:
    """One image per camera the head reads, under its dataset key, as uint8 (H, W, 3)."""
    cameras = {camera.name: camera for camera in workspace.robot.cameras}
    return {
        workspace.features.cameras[name]: rng.integers(0, 255, (cameras[name].height, cameras[name].width, 3), dtype=np.uint8)
        for name in workspace.head.cameras
    }


def our_observation(workspace, images: dict, proprio: np.ndarray) -> dict:
    keys = {key: name for name, key in workspace.features.cameras.items()}
    return {"images": {keys[key]: image for key, image in images.items()}, "proprio": proprio, "instruction": INSTRUCTION}


def test_the_exported_policy_reads_and_commands_in_the_followers_units_and_order(follower):
    workspace, episodes, heads, folder, names = follower
    config = json.loads((folder / "config.json").read_text())
    assert config["state_names"] == names
    assert config["input_features"]["observation.state"]["shape"] == [7]
    assert config["output_features"]["action"]["shape"] == [7]
    assert json.loads((heads / "airbot_abs_joint.json").read_text())["recorded_state_names"] == names

    policy, preprocessor, postprocessor = lerobot_policy(folder)
    reference = Policy.load(workspace, heads)
    interface, executor = workspace.interface(), None
    rng = np.random.default_rng(0)
    policy.reset()
    for ours in episodes[0]["observation.state"][:6]:
        state = as_follower(ours).astype(np.float32)  # what the follower observes: degrees, reversed, gripper 0-100
        images = random_images(workspace, rng)
        sent = postprocessor(policy.select_action(preprocessor(frame(images, state))))[0].numpy()
        proprio = from_follower(state.astype(np.float64))
        if executor is None:
            executor = InterfaceExecutor(interface, workspace.kinematics(), proprio[:6], gripper_start=proprio[6:])
        command = executor.step(reference.act(our_observation(workspace, images, proprio)))
        np.testing.assert_allclose(sent, as_follower(np.concatenate([command.q, command.gripper])), atol=1e-4)
    assert abs(sent[0]) > 1.0 or abs(sent[-1]) > 1.0  # in degrees and percent, not rad and openings


def test_with_gripper_range_alone_only_the_grippers_convert(demo_dataset, random_extractor, tmp_path):
    workspace = load_workspace(new_robot("airbot", out=tmp_path / "airbot"))
    features = yaml.safe_load((workspace.root / FEATURES_FILE).read_text())
    (workspace.root / FEATURES_FILE).write_text(yaml.safe_dump({**features, "gripper_range": [0, 100]}, sort_keys=False))
    workspace = load_workspace(workspace.root)
    train_head(workspace, demo_dataset, tmp_path / "heads", random_extractor, TrainConfig(steps=5, batch_size=8), progress=False)
    folder = export(workspace, tmp_path / "heads", tmp_path / "exported")
    assert json.loads((folder / "config.json").read_text())["state_names"] is None

    policy, preprocessor, postprocessor = lerobot_policy(folder)
    reference = Policy.load(workspace, tmp_path / "heads")
    rng = np.random.default_rng(1)
    home = np.array(workspace.robot.arms[0].home)
    policy.reset()
    executor = None
    for gripper in (60.0, 40.0, 20.0):
        state = np.concatenate([home + rng.normal(0, 0.01, 6), [gripper]]).astype(np.float32)
        images = random_images(workspace, rng)
        sent = postprocessor(policy.select_action(preprocessor(frame(images, state))))[0].numpy()
        proprio = np.concatenate([state[:6].astype(np.float64), [gripper / 100]])
        if executor is None:
            executor = InterfaceExecutor(workspace.interface(), workspace.kinematics(), proprio[:6], gripper_start=proprio[6:])
        command = executor.step(reference.act(our_observation(workspace, images, proprio)))
        np.testing.assert_allclose(sent, np.concatenate([command.q, command.gripper * 100]), atol=1e-4)


def refused_export(workspace, heads, out, monkeypatch, capsys) -> str:
    monkeypatch.setattr(sys, "argv", ["uniact-adapt", "export", str(workspace.root), "--head", str(heads), "--out", str(out)])
    with pytest.raises(SystemExit) as exit_info:
        cli_main()
    assert exit_info.value.code == 1
    assert not out.exists()
    error = capsys.readouterr().err.strip()
    assert "\n" not in error
    return error


def test_export_refuses_a_mapping_the_command_cannot_be_written_back_in(follower, tmp_path, monkeypatch, capsys):
    workspace, _, heads, _, names = follower
    joints = workspace.robot.arms[0].joints
    copied = load_workspace(shutil.copytree(workspace.root, tmp_path / "airbot"))
    # joint5 taken from joint6.pos: the command's joint5.pos would come from no entry.
    dimensions = [{"name": f"{joint}.pos", "scale": DEGREES} for joint in joints] + [{"name": "gripper.pos", "scale": 0.01}]
    dimensions[4]["name"] = "joint6.pos"
    wrong = map_follower_like(copied, joints, state_dimensions=dimensions)
    error = refused_export(wrong, heads, tmp_path / "exported", monkeypatch, capsys)
    assert error == (
        f"error: {wrong.root / FEATURES_FILE}: state_dimensions: no entry maps the recorded dimension(s) joint5.pos of the head's "
        f"recorded state ({', '.join(names)}); the joint command is written back in each of them, so map each exactly once"
    )

    # A head trained before it recorded its state names cannot write the command back either.
    old_heads = shutil.copytree(heads, tmp_path / "old_heads")
    record = json.loads((old_heads / "airbot_abs_joint.json").read_text())
    del record["recorded_state_names"]
    (old_heads / "airbot_abs_joint.json").write_text(json.dumps(record))
    error = refused_export(workspace, old_heads, tmp_path / "exported", monkeypatch, capsys)
    assert "state_dimensions is set, but the head recorded no state names" in error and "train it again" in error


def test_the_conversion_goes_both_ways_and_names_what_cannot_be_written_back():
    dimensions = [{"name": "b", "scale": DEGREES}, {"name": "a", "scale": 2.0, "offset": 1.0}, {"name": "g", "scale": 0.01}]
    mapping = FeatureMapping(cameras={}, state_dimensions=dimensions)
    recorded = np.array([[10.0, 90.0, 50.0, 7.0]])
    names = ["a", "b", "g", "extra"]
    ours = mapping.state_as_ours(recorded, names, [2])
    np.testing.assert_allclose(ours, [[np.pi / 2, 21.0, 0.5]])
    assert "no entry maps the recorded dimension(s) extra" in mapping.state_write_back_problem(names)
    np.testing.assert_allclose(mapping.state_as_recorded(ours, names[:3], [2]), recorded[:, :3])
    assert mapping.state_write_back_problem(names[:3]) is None
    ranged = FeatureMapping(cameras={}, gripper_range=(100.0, 0.0))
    np.testing.assert_allclose(ranged.state_as_ours([[0.3, 25.0]], None, [1]), [[0.3, 0.75]])
    np.testing.assert_allclose(ranged.state_as_recorded([[0.3, 0.75]], None, [1]), [[0.3, 25.0]])
    assert ranged.state_write_back_problem(None) is None
    assert "restore them" in ranged.state_write_back_problem(["a"])
