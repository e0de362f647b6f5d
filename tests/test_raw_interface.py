"""Interface `raw`: a LeRobot dataset whose action space is none of ours (a mobile base with a lift,
written through LeRobot's own API) trains a head on its own action vector, in its own names; the
envelope refuses non-finite actions and clips to the bounds measured on the data; the exported
LeRobot policy acts as Policy + envelope do; the simulator commands refuse the workspace."""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest
import torch
import yaml
from conftest import lerobot_policy
from typer.testing import CliRunner

from uniact_adapt.describe import describe_interfaces
from uniact_adapt.errors import ConfigError, NonFiniteActionError, UniactError
from uniact_adapt.interfaces.raw import BOUNDS_MARGIN
from uniact_adapt.policy import Policy
from uniact_adapt.scaffold import new_robot
from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt.workspace import FEATURES_FILE, HEAD_FILE, ROBOT_FILE, load_workspace
from uniact_adapt_cli import model_commands, robot_commands, sim_commands, train_commands  # noqa: F401  (registers the commands)
from uniact_adapt_cli.app import app
from uniact_adapt_cli.main import main as cli_main

ACTIONS = ["base.vx", "base.vy", "base.wz", "lift.height", "claw.percent"]
STATES = ["base.x", "base.y", "base.theta", "lift.height"]
HEIGHT, WIDTH = 24, 40
INSTRUCTION = "drive to the shelf and pick the box"


@pytest.fixture(scope="module")
def rover(tmp_path_factory, random_extractor):
    """The dataset (2 episodes of 15 frames; velocities, a height in m and a claw from 0 to 100), the
    workspace `new-robot --interface raw --dataset` makes of it, a head trained on it and its export."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("raw")
    image = {"dtype": "video", "shape": (HEIGHT, WIDTH, 3), "names": ["height", "width", "channels"]}
    features = {
        "observation.images.front": image,
        "observation.state": {"dtype": "float32", "shape": (len(STATES),), "names": STATES},
        "action": {"dtype": "float32", "shape": (len(ACTIONS),), "names": ACTIONS},
    }
    dataset = LeRobotDataset.create("someone/rover", fps=10, root=root / "rover_demos", features=features, use_videos=True)
    rng = np.random.default_rng(0)
    actions = []
    for episode in range(2):
        for t in range(15):
            action = np.array(
                [0.4 * np.sin(t / 3 + episode), 0.1 * t, -0.5 + 0.1 * episode, 0.2 + 0.01 * t, 100.0 * (t > 7)], dtype=np.float32
            )
            state = np.array([0.04 * t, 0.01 * t, 0.1 * episode, 0.2 + 0.01 * t], dtype=np.float32)
            frame = {"observation.images.front": rng.integers(0, 255, (HEIGHT, WIDTH, 3), dtype=np.uint8)}
            dataset.add_frame({**frame, "observation.state": state, "action": action, "task": INSTRUCTION})
            actions.append(action)
        dataset.save_episode()
    dataset.finalize()

    runner = CliRunner()
    made = runner.invoke(
        app, ["new-robot", "rover", "--interface", "raw", "--dataset", str(root / "rover_demos"), "--out", str(root / "rover")]
    )
    assert made.exit_code == 0, made.output
    workspace = load_workspace(root / "rover")
    train_head(workspace, root / "rover_demos", root / "heads", random_extractor, TrainConfig(steps=10, batch_size=8), progress=False)
    exported = runner.invoke(app, ["export", str(root / "rover"), "--head", str(root / "heads"), "--out", str(root / "exported")])
    assert exported.exit_code == 0, exported.output
    return workspace, root / "rover_demos", root / "heads", root / "exported", np.array(actions, dtype=np.float64)


def observations(steps):
    rng = np.random.default_rng(1)
    for _ in range(steps):
        yield {
            "images": {"front": rng.integers(0, 255, (HEIGHT, WIDTH, 3), dtype=np.uint8)},
            "proprio": rng.normal(0.2, 0.1, len(STATES)).astype(np.float32).astype(np.float64),
            "instruction": INSTRUCTION,
        }


def test_new_robot_makes_a_raw_workspace_from_the_dataset(rover):
    workspace, *_ = rover
    assert yaml.safe_load((workspace.root / ROBOT_FILE).read_text()) == {
        "name": "rover",
        "interface": "raw",
        "cameras": [{"name": "front", "width": WIDTH, "height": HEIGHT}],
    }
    assert yaml.safe_load((workspace.root / FEATURES_FILE).read_text()) == {
        "cameras": {"front": "observation.images.front"},
        "state": "observation.state",
        "action": "action",
    }
    assert workspace.raw and workspace.task is None and workspace.urdf_path is None
    assert workspace.head.cameras == ["front"] and workspace.head.use_proprio


def test_a_raw_head_predicts_the_dataset_actions_in_its_names_within_bounds_stored_in_its_json(rover):
    workspace, _, heads, _, actions = rover
    policy = Policy.load(workspace, heads)
    assert policy.action_names == ACTIONS
    record = json.loads((heads / "rover_raw.json").read_text())
    assert record["interface"] == "raw" and record["action_names"] == ACTIONS and record["inputs"]["proprio_dim"] == len(STATES)
    low, high = actions.min(0), actions.max(0)
    np.testing.assert_allclose(record["action_bounds"]["lower"], low - BOUNDS_MARGIN * (high - low), atol=1e-6)
    np.testing.assert_allclose(record["action_bounds"]["upper"], high + BOUNDS_MARGIN * (high - low), atol=1e-6)
    assert record["action_bounds"]["margin"] == BOUNDS_MARGIN
    observation = next(observations(1))
    assert policy.predict_chunk(observation).shape == (workspace.head.chunk_length, len(ACTIONS))
    assert policy.act(observation).shape == (len(ACTIONS),)


def test_the_raw_envelope_refuses_non_finite_actions_and_clips_to_the_measured_bounds(rover):
    workspace, _, heads, _, actions = rover
    interface = Policy.load(workspace, heads).interface
    lower, upper = np.array(interface.bounds.lower), np.array(interface.bounds.upper)
    inside = actions[3]
    np.testing.assert_array_equal(interface.safe_action(inside), inside)
    far = inside.copy()
    far[0], far[4] = 1e3, -1e3  # base.vx far above its range, the claw far below
    clipped = interface.safe_action(far)
    assert clipped[0] == upper[0] and clipped[4] == lower[4]
    np.testing.assert_array_equal(clipped[1:4], inside[1:4])
    far[2] = np.nan
    with pytest.raises(NonFiniteActionError, match=r"raw action is not finite \(base.wz=nan\)"):
        interface.safe_action(far)


def test_the_exported_raw_policy_acts_as_policy_and_its_envelope_do(rover, monkeypatch):
    workspace, _, heads, folder, _ = rover
    policy, preprocessor, postprocessor = lerobot_policy(folder)
    assert policy.config.output_features["action"].shape == (len(ACTIONS),)
    assert policy.config.input_features["observation.state"].shape == (len(STATES),)
    assert policy.config.input_features["observation.images.front"].shape == (3, HEIGHT, WIDTH)
    reference = Policy.load(workspace, heads)
    policy.reset()
    for observation in observations(5):
        frame = {
            "observation.images.front": torch.as_tensor(observation["images"]["front"]).permute(2, 0, 1).float() / 255,
            "observation.state": torch.as_tensor(observation["proprio"], dtype=torch.float32),
            "task": INSTRUCTION,
        }
        action = postprocessor(policy.select_action(preprocessor(frame)))
        expected = reference.interface.safe_action(reference.act(observation))
        np.testing.assert_allclose(action[0].numpy(), expected, atol=1e-5)
    chunk = policy.predict_action_chunk(preprocessor(frame))
    assert chunk.shape == (1, reference.chunk_length, len(ACTIONS))
    predicted = np.full((reference.chunk_length, len(ACTIONS)), 1e3)
    monkeypatch.setattr(policy.policy, "predict_chunk", lambda observation, code=None: predicted)
    policy.reset()
    np.testing.assert_allclose(policy.select_action(preprocessor(frame))[0].numpy(), reference.interface.bounds.upper, rtol=1e-6)
    predicted[:] = np.nan
    policy.reset()
    with pytest.raises(NonFiniteActionError, match="raw action is not finite"):
        policy.select_action(preprocessor(frame))


def test_a_raw_head_without_proprio_is_exported_without_the_state(rover, tmp_path, random_extractor):
    workspace, dataset, *_ = rover
    copy = tmp_path / "rover"
    shutil.copytree(workspace.root, copy, ignore=shutil.ignore_patterns("heads", "exported"))
    head = yaml.safe_load((copy / HEAD_FILE).read_text())
    (copy / HEAD_FILE).write_text(yaml.safe_dump({**head, "use_proprio": False}))
    train_head(load_workspace(copy), dataset, tmp_path / "heads", random_extractor, TrainConfig(steps=2, batch_size=8), progress=False)
    result = CliRunner().invoke(app, ["export", str(copy), "--head", str(tmp_path / "heads"), "--out", str(tmp_path / "exported")])
    assert result.exit_code == 0, result.output
    policy, preprocessor, _ = lerobot_policy(tmp_path / "exported")
    assert set(policy.config.input_features) == {"observation.images.front"}
    observation = next(observations(1))
    frame = {
        "observation.images.front": torch.as_tensor(observation["images"]["front"]).permute(2, 0, 1).float() / 255,
        "task": INSTRUCTION,
    }
    reference = Policy.load(copy, tmp_path / "heads")
    expected = reference.interface.safe_action(reference.act({**observation, "proprio": None}))
    np.testing.assert_allclose(policy.select_action(preprocessor(frame))[0].numpy(), expected, atol=1e-5)


@pytest.mark.parametrize(
    ("command", "what"),
    [
        (["collect", "{ws}", "--episodes", "1", "--out", "{tmp}/demos"], "`uniact-adapt collect` (the scripted expert in the simulator)"),
        (["eval", "{ws}", "--head", "{heads}", "--episodes", "1"], "`uniact-adapt eval` (closed-loop rollouts in the simulator)"),
        (["check", "{ws}", "--out", "{tmp}/check"], "`uniact-adapt check`"),
    ],
)
def test_the_simulator_commands_refuse_a_raw_workspace_in_one_line(rover, tmp_path, monkeypatch, capsys, command, what):
    workspace, _, heads, _, _ = rover
    argv = [part.format(ws=workspace.root, heads=heads, tmp=tmp_path) for part in command]
    monkeypatch.setattr(sys, "argv", ["uniact-adapt", *argv])
    with pytest.raises(SystemExit) as exit_info:
        cli_main()
    assert exit_info.value.code == 1
    assert capsys.readouterr().err.strip() == (
        f"error: {workspace.root / ROBOT_FILE}: interface raw has no URDF or kinematic model, so {what} is not available; "
        "a raw head runs through `Policy` or `uniact-adapt export` (docs/lerobot.md#raw-actions)"
    )
    assert [path.name for path in tmp_path.iterdir()] in ([], ["feature-cache"])  # nothing written


def test_a_raw_workspace_refuses_kinematic_fields_and_feature_conversions(rover, tmp_path):
    workspace, *_ = rover
    copy = tmp_path / "rover"
    shutil.copytree(workspace.root, copy, ignore=shutil.ignore_patterns("heads"))
    spec = yaml.safe_load((copy / ROBOT_FILE).read_text())
    (copy / ROBOT_FILE).write_text(yaml.safe_dump({**spec, "urdf": "rover.urdf"}))
    with pytest.raises(ConfigError, match="interface raw has no kinematic model, so urdf do not apply"):
        load_workspace(copy)
    (copy / ROBOT_FILE).write_text(yaml.safe_dump(spec))
    mapping = yaml.safe_load((copy / FEATURES_FILE).read_text())
    (copy / FEATURES_FILE).write_text(yaml.safe_dump({**mapping, "gripper_range": [0, 100]}))
    with pytest.raises(ConfigError, match=r"features.yaml: gripper_range: does not apply with interface raw"):
        load_workspace(copy)
    with pytest.raises(ConfigError, match=r"robot.yaml: interface: raw: its action names are its dataset's \(meta/info.json\)"):
        describe_interfaces(str(copy))
    with pytest.raises(UniactError, match="--interface raw takes the robot's cameras, state and action from a LeRobot dataset"):
        new_robot("rover2", interface="raw", out=tmp_path / "rover2")
