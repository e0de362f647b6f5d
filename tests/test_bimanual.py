"""Bimanual AIRBOT with the ACT head: bad input refused before anything is written, and a tiny ACT
head trained on three views and 14-d proprio that drives a Policy with temporal ensembling."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import write_demo_dataset

from uniact_adapt.config import dump_model, load_model, write_text_atomic
from uniact_adapt.errors import UniactError
from uniact_adapt.heads.config import ACTHeadConfig, HeadConfig
from uniact_adapt.scaffold import new_robot
from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt.workspace import HEAD_FILE, load_workspace
from uniact_adapt_cli.main import main as cli_main

CAMERAS = ("top", "left_wrist", "right_wrist")
IMAGE_SIZE = 32
INSTRUCTION = "hand the pen to the right arm and put it in the green zone"


def run_cli(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    """The installed command's entry point in this process (no interpreter start-up): exit status and stderr."""
    monkeypatch.setattr(sys, "argv", ["uniact-adapt", *args])
    capsys.readouterr()  # drop what earlier steps printed (dataset writing's progress bars)
    with pytest.raises(SystemExit) as exit_info:
        cli_main()
    return exit_info.value.code, capsys.readouterr().err


def tiny_act_workspace(folder: Path):
    """The scaffolded bimanual ACT workspace with head.yaml edited down to a few thousand parameters."""
    new_robot("airbot_bimanual", interface="bimanual_abs_joint", head="act", out=folder)
    head = load_model(HeadConfig, folder / HEAD_FILE)
    tiny = ACTHeadConfig(d_model=32, n_heads=2, encoder_layers=1, decoder_layers=1, feedforward=64)
    write_text_atomic(folder / HEAD_FILE, dump_model(head.model_copy(update={"act": tiny}), "tiny ACT head for tests"))
    return load_workspace(folder)


@pytest.fixture(scope="module")
def bimanual_action_names(tmp_path_factory):
    folder = new_robot("airbot_bimanual", interface="bimanual_abs_joint", out=tmp_path_factory.mktemp("names") / "bi")
    return load_workspace(folder).interface().action_names


@pytest.fixture(scope="module")
def bimanual_demos(tmp_path_factory, bimanual_action_names):
    return write_demo_dataset(
        tmp_path_factory.mktemp("bimanual") / "demos",
        bimanual_action_names,
        cameras=CAMERAS,
        episodes=2,
        frames=6,
        size=IMAGE_SIZE,
        state_dim=14,
    )


@pytest.mark.parametrize(
    ("robot", "interface", "words"),
    [
        ("airbot", "bimanual_abs_joint", "is for 2-arm robots but airbot has 1 arm(s)"),
        ("airbot_bimanual", "abs_joint", "is for 1-arm robots but airbot_bimanual has 2 arm(s)"),
    ],
)
def test_interface_for_the_wrong_number_of_arms_writes_nothing(tmp_path, monkeypatch, capsys, robot, interface, words):
    monkeypatch.chdir(tmp_path)
    status, stderr = run_cli(monkeypatch, capsys, "new-robot", robot, "--interface", interface, "--head", "act")
    assert status == 1
    assert stderr.startswith("error: ") and stderr.count("\n") == 1 and words in stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("dataset", "words"),
    [
        (dict(cameras=("top", "left_wrist")), "no camera 'right_wrist' key 'observation.images.right_wrist'"),
        (dict(cameras=CAMERAS, state_dim=7), "has shape (7,), the ACT head of airbot_bimanual (2 arm(s)) expects (14,)"),
    ],
    ids=["missing_wrist_camera", "single_arm_proprio"],
)
def test_train_refuses_a_dataset_the_head_cannot_read(
    tmp_path, monkeypatch, capsys, bimanual_action_names, feature_cache_dir, dataset, words
):
    workspace = tiny_act_workspace(tmp_path / "bi")
    demos = write_demo_dataset(
        tmp_path / "demos", bimanual_action_names, episodes=1, frames=2, size=IMAGE_SIZE, **{"state_dim": 14, **dataset}
    )
    heads = tmp_path / "heads"
    status, stderr = run_cli(
        monkeypatch,
        capsys,
        "train",
        str(workspace.root),
        "--dataset",
        str(demos),
        "--out",
        str(heads),
        "--extractor",
        "uniact-mini-random",
        "--steps",
        "1",
    )
    assert status == 1
    assert stderr.startswith("error: ") and stderr.count("\n") == 1 and words in stderr
    assert not heads.exists() and not feature_cache_dir.exists()


def test_tiny_act_head_trains_on_three_views_and_acts_on_whole_chunks(tmp_path, bimanual_demos, random_extractor):
    from uniact_adapt.policy import Policy

    workspace = tiny_act_workspace(tmp_path / "bi")
    heads = tmp_path / "heads"
    result = train_head(workspace, bimanual_demos, heads, random_extractor, TrainConfig(steps=3, batch_size=8), progress=False)
    assert result.steps == 3 and np.isfinite(result.train_loss)

    policy = Policy.load(workspace, heads)
    assert policy.execution_settings == {"execution": "open_loop", "open_loop_steps": 16}  # new-robot's ACT default
    assert policy.metadata.inputs.num_views == 3 and policy.metadata.inputs.proprio_dim == 14
    rng = np.random.default_rng(0)
    images = {camera: rng.integers(0, 255, (IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8) for camera in CAMERAS}
    observation = {"images": images, "proprio": rng.normal(size=14), "instruction": INSTRUCTION}
    policy.reset()
    chunk = policy.predict_chunk(observation)
    actions = [policy.act(observation) for _ in range(2)]  # the first chunk's first two actions
    assert all(a.shape == (14,) and np.isfinite(a).all() for a in actions)
    np.testing.assert_allclose(actions, chunk[:2], rtol=1e-5, atol=1e-6)

    with pytest.raises(UniactError, match=r"proprio has shape \(7,\), the head expects \(14,\)"):
        policy.act({**observation, "proprio": np.zeros(7)})
    without_wrist = {camera: image for camera, image in images.items() if camera != "right_wrist"}
    with pytest.raises(UniactError, match="no image from camera"):
        policy.act({**observation, "images": without_wrist})


CPU_ACT = {"d_model": 256, "n_heads": 8, "encoder_layers": 2, "decoder_layers": 1, "feedforward": 1024}
PAPER_ACT = {"d_model": 512, "n_heads": 8, "encoder_layers": 4, "decoder_layers": 2, "feedforward": 2048}


@pytest.mark.parametrize(
    ("act_size", "sizes", "note"),
    [(None, CPU_ACT, "act: a CPU size"), ("paper", PAPER_ACT, "act: UniAct's decoder size")],
    ids=["default_cpu", "paper"],
)
def test_new_robot_writes_an_explicit_act_block_of_the_chosen_size(tmp_path, monkeypatch, capsys, act_size, sizes, note):
    import yaml

    folder = tmp_path / "bi"
    size_option = ["--act-size", act_size] if act_size else []
    status, stderr = run_cli(
        monkeypatch,
        capsys,
        "new-robot",
        "airbot_bimanual",
        "--interface",
        "bimanual_abs_joint",
        "--head",
        "act",
        *size_option,
        "--out",
        str(folder),
    )
    assert status == 0, stderr
    text = (folder / HEAD_FILE).read_text()
    assert f"# {note}" in text  # the header says which size is written and how to get the other
    assert {key: yaml.safe_load(text)["act"][key] for key in sizes} == sizes  # written out, not left to defaults
    head = load_workspace(folder).head
    assert head.act.model_dump(include=set(sizes)) == sizes


def test_new_robot_refuses_an_unknown_act_size(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    status, stderr = run_cli(
        monkeypatch, capsys, "new-robot", "airbot_bimanual", "--interface", "bimanual_abs_joint", "--head", "act", "--act-size", "huge"
    )
    assert status == 1
    assert stderr.startswith("error: ") and stderr.count("\n") == 1 and "unknown ACT size 'huge'; valid: paper, cpu" in stderr
    assert list(tmp_path.iterdir()) == []
