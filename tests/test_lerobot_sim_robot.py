"""A workspace's simulated scene as a LeRobot robot (the lerobot_robot_uniact_sim plugin), driven by
LeRobot's own `lerobot-record` with an exported head, and by hand as LeRobot drives hardware."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import small_workspace
from typer.testing import CliRunner

from uniact_adapt.data.reading import open_local
from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt_cli import model_commands  # noqa: F401  (registers the commands on `app`)
from uniact_adapt_cli.app import app

EPISODE_TIME_S = 0.5


@pytest.fixture(scope="module")
def exported(demo_dataset, random_extractor, tmp_path_factory):
    """A small-camera AIRBOT workspace, its default head a few steps trained, exported with the CLI."""
    root = tmp_path_factory.mktemp("sim-robot")
    workspace = small_workspace(root / "airbot")
    train_head(workspace, demo_dataset, root / "heads", random_extractor, TrainConfig(steps=20, batch_size=8), progress=False)
    result = CliRunner().invoke(app, ["export", str(workspace.root), "--head", str(root / "heads"), "--out", str(root / "exported")])
    assert result.exit_code == 0, result.output
    return workspace, root / "exported"


def sim_robot(workspace, **settings):
    """What `--robot.type=uniact_sim --robot.workspace=DIR` gives a LeRobot script."""
    from lerobot.robots.utils import make_robot_from_config
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    from lerobot.robots.config import RobotConfig

    config = RobotConfig.get_choice_class("uniact_sim")(workspace=str(workspace.root), **settings)
    return make_robot_from_config(config)


def test_the_robot_shows_the_workspace_joints_and_cameras_and_starts_each_episode_from_its_seed(exported):
    workspace, _ = exported
    robot = sim_robot(workspace, seed=7)
    joints = [f"joint{i}.pos" for i in range(1, 7)] + ["gripper.pos"]
    assert list(robot.action_features) == joints
    assert robot.observation_features["primary"] == (32, 32, 3)
    robot.connect()
    try:
        first = robot.get_observation()
        assert first["primary"].shape == (32, 32, 3) and first["primary"].dtype == np.uint8
        home = workspace.robot.arms[0].home
        np.testing.assert_allclose([first[j] for j in joints[:-1]], home, atol=1e-3)
        target = {**{j: first[j] for j in joints}, "joint1.pos": first["joint1.pos"] + 10.0}  # far past the per-step limit
        sent = robot.send_action(target)
        assert 0 < sent["joint1.pos"] - first["joint1.pos"] < 1.0  # the envelope's per-step limit, not the 10 rad asked
        robot.send_action({**target, "joint2.pos": float("nan")})
        moved = robot.get_observation()
        assert moved["joint1.pos"] > home[0] + 0.01
        robot.reset()  # what a script does between episodes: seed 8's scene, the arm back home
        again = robot.get_observation()
        np.testing.assert_allclose([again[j] for j in joints[:-1]], home, atol=1e-3)
    finally:
        robot.disconnect()
    # Seed 8's episode sent no action, so only seed 7's is an outcome; its NaN action was refused.
    assert [(o.seed, o.steps, o.refused_steps) for o in robot.outcomes] == [(7, 2, 1)]


def test_lerobot_record_drives_the_simulated_robot_with_an_exported_head_into_a_loadable_dataset(exported, tmp_path):
    workspace, policy_folder = exported
    rate = workspace.robot.control_rate_hz
    results = tmp_path / "episodes.jsonl"
    command = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_record",
        "--robot.type=uniact_sim",
        f"--robot.workspace={workspace.root}",
        f"--robot.episode_time_s={EPISODE_TIME_S}",
        f"--robot.results={results}",
        f"--policy.path={policy_folder}",
        "--dataset.repo_id=local/eval_uniact_sim",
        f"--dataset.root={tmp_path / 'rollouts'}",
        f"--dataset.fps={rate:g}",
        f"--dataset.episode_time_s={EPISODE_TIME_S}",
        "--dataset.reset_time_s=0",
        "--dataset.num_episodes=2",
        "--dataset.single_task=stack the small cube on the cuboid",
        "--dataset.push_to_hub=false",
        "--display_data=false",
        "--play_sounds=false",
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]

    dataset = open_local("local/eval_uniact_sim", tmp_path / "rollouts")
    assert dataset.meta.total_episodes == 2
    assert dataset.meta.robot_type == "uniact_sim"
    frame = dataset[0]
    assert frame["observation.state"].shape == (7,) and frame["action"].shape == (7,)
    assert frame["observation.images.primary"].shape == (3, 32, 32)
    # The robot's scenes line up with LeRobot's episodes, however fast the loop ran: one seed per
    # episode, as many simulated steps as recorded frames.
    outcomes = [json.loads(line) for line in results.read_text().splitlines()]
    first_seed = workspace.task.seed
    assert [o["seed"] for o in outcomes] == [first_seed, first_seed + 1]
    assert [o["steps"] for o in outcomes] == list(dataset.meta.episodes["length"])
    assert all(o["steps"] >= 1 for o in outcomes)
