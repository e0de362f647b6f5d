"""An adapted head as a LeRobot policy: `uniact-adapt export`, loaded by LeRobot through the
lerobot_policy_uniact plugin by its type name, acting as `Policy` + interface + safety envelope do."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch
from conftest import lerobot_policy
from typer.testing import CliRunner

from uniact_adapt.errors import NonFiniteObservationError
from uniact_adapt.interfaces import InterfaceExecutor
from uniact_adapt.policy import Policy
from uniact_adapt.scaffold import new_robot
from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt.workspace import load_workspace
from uniact_adapt_cli import model_commands  # noqa: F401  (registers the commands on `app`)
from uniact_adapt_cli.app import app
from uniact_adapt_cli.main import main as cli_main

INSTRUCTION = "stack the small cube on the cuboid"


@pytest.fixture(scope="module")
def exported(demo_dataset, random_extractor, tmp_path_factory):
    """The AIRBOT workspace's default head (primary + wrist, proprio, ensembled chunks), a few
    steps trained, exported with the CLI."""
    root = tmp_path_factory.mktemp("export")
    workspace = load_workspace(new_robot("airbot", out=root / "airbot"))
    train_head(workspace, demo_dataset, root / "heads", random_extractor, TrainConfig(steps=20, batch_size=8), progress=False)
    result = CliRunner().invoke(app, ["export", str(workspace.root), "--head", str(root / "heads"), "--out", str(root / "exported")])
    assert result.exit_code == 0, result.output
    return workspace, root / "heads", root / "exported"


def observations(workspace, steps):
    rng = np.random.default_rng(0)
    home = np.array(workspace.robot.arms[0].home)
    for _ in range(steps):
        images = {c.name: rng.integers(0, 255, (c.height, c.width, 3), dtype=np.uint8) for c in workspace.robot.cameras}
        yield {"images": images, "proprio": np.concatenate([home + rng.normal(0, 0.01, home.shape), [1.0]]), "instruction": INSTRUCTION}


def as_lerobot_frame(observation) -> dict:
    """An observation as LeRobot's record loop hands it to the preprocessor: float images in [0, 1], channels first."""
    frame = {
        f"observation.images.{name}": torch.as_tensor(image).permute(2, 0, 1).float() / 255 for name, image in observation["images"].items()
    }
    return {**frame, "observation.state": torch.as_tensor(observation["proprio"], dtype=torch.float32), "task": INSTRUCTION}


def test_the_exported_policy_acts_as_policy_interface_and_envelope_do(exported):
    workspace, heads, folder = exported
    policy, preprocessor, postprocessor = lerobot_policy(folder)
    reference = Policy.load(workspace, heads)
    assert policy.policy.execution == reference.execution == "ensemble"
    interface, executor = workspace.interface(), None
    policy.reset()
    for observation in observations(workspace, 6):
        action = postprocessor(policy.select_action(preprocessor(as_lerobot_frame(observation))))
        if executor is None:
            executor = InterfaceExecutor(
                interface, workspace.kinematics(), observation["proprio"][:6], gripper_start=observation["proprio"][6:]
            )
        command = executor.step(reference.act({**observation, "proprio": observation["proprio"].astype(np.float32).astype(np.float64)}))
        np.testing.assert_allclose(action[0].numpy(), np.concatenate([command.q, command.gripper]), atol=1e-5)
    assert policy.predict_action_chunk(preprocessor(as_lerobot_frame(observation))).shape == (1, reference.chunk_length, 7)


def test_the_exported_policy_holds_the_last_safe_command_when_the_head_predicts_nan(exported, monkeypatch):
    workspace, _, folder = exported
    policy, preprocessor, _ = lerobot_policy(folder)
    policy.reset()
    first, second = list(observations(workspace, 2))
    moved = policy.select_action(preprocessor(as_lerobot_frame(first)))[0].numpy()
    monkeypatch.setattr(policy.policy, "predict_chunk", lambda observation, code=None: np.full((policy.policy.chunk_length, 7), np.nan))
    policy.policy.reset()  # no earlier chunk left to ensemble: only the NaN one
    held = policy.select_action(preprocessor(as_lerobot_frame(second)))[0].numpy()
    assert np.isfinite(held).all()
    np.testing.assert_array_equal(held, moved)
    frame = as_lerobot_frame(second)
    frame["observation.state"][2] = float("nan")
    with pytest.raises(NonFiniteObservationError, match="proprio is not finite at index 2"):
        policy.select_action(preprocessor(frame))


def test_export_refuses_an_existing_folder_and_leaves_it_as_it_was(exported, monkeypatch, capsys):
    workspace, heads, folder = exported
    before = sorted(p.name for p in folder.iterdir())
    monkeypatch.setattr(sys, "argv", ["uniact-adapt", "export", str(workspace.root), "--head", str(heads), "--out", str(folder)])
    with pytest.raises(SystemExit) as exit_info:
        cli_main()
    assert exit_info.value.code == 1
    assert capsys.readouterr().err.strip() == f"error: {folder} already exists; choose another --out"
    assert sorted(p.name for p in folder.iterdir()) == before
    assert {"config.json", "workspace", "heads", "policy_preprocessor.json", "policy_postprocessor.json"} <= set(before)


def test_lerobot_cannot_train_or_build_a_uniact_policy_without_an_export(exported):
    from lerobot.configs.policies import PreTrainedConfig

    _, _, folder = exported
    policy, _, _ = lerobot_policy(folder)
    with pytest.raises(NotImplementedError, match="train with `uniact-adapt train`"):
        policy.forward({})
    with pytest.raises(ValueError, match="loaded from a folder written by `uniact-adapt export`"):
        type(policy)(PreTrainedConfig.from_pretrained(folder))
