"""`uniact-adapt play`: a chosen sequence of universal actions, decoded by a head in the scene."""

from __future__ import annotations

import json
import sys

import av
import numpy as np
import pytest
from conftest import small_workspace

from uniact_adapt.training.trainer import TrainConfig, train_head
from uniact_adapt_cli.main import main as cli_main


@pytest.fixture(scope="module")
def heads(demo_dataset, random_extractor, tmp_path_factory):
    """The small AIRBOT workspace, a head trained a few steps with u* and one without."""
    root = tmp_path_factory.mktemp("play")
    workspace = small_workspace(root / "airbot")
    for name, universal in (("with_u", True), ("without_u", False)):
        config = TrainConfig(steps=20, batch_size=8, universal_action=universal)
        train_head(workspace, demo_dataset, root / name, random_extractor, config, progress=False)
    return workspace, root


def run_cli(monkeypatch, capsys, *args) -> tuple[int, str, str]:
    monkeypatch.setattr(sys, "argv", ["uniact-adapt", *map(str, args)])
    capsys.readouterr()
    code = 0
    try:
        cli_main()
    except SystemExit as exit_info:
        code = exit_info.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_play_executes_the_codes_and_writes_a_video(heads, tmp_path, monkeypatch, capsys):
    workspace, root = heads
    video = tmp_path / "play.mp4"
    args = ["play", workspace.root, "--head", root / "with_u", "--codes", "17,17,42", "--steps-per-code", "2", "--json"]
    code, out, err = run_cli(monkeypatch, capsys, *args, "--video", video)
    assert code == 0, err
    report = json.loads(out)
    assert [step["code"] for step in report["codes"]] == [17, 17, 42] and report["steps"] == 6
    assert report["codes"][1]["tcp_start"] == report["codes"][0]["tcp_end"]
    with av.open(str(video)) as container:
        assert container.streams.video[0].frames == 6
    # Deterministic from the seed, and steered by the code: another code ends elsewhere.
    again = json.loads(run_cli(monkeypatch, capsys, *args)[1])
    assert again["codes"] == report["codes"]
    other = json.loads(
        run_cli(
            monkeypatch,
            capsys,
            "play",
            workspace.root,
            "--head",
            root / "with_u",
            "--codes",
            "200,200,200",
            "--steps-per-code",
            "2",
            "--json",
        )[1]
    )
    assert not np.allclose(other["codes"][-1]["tcp_end"], report["codes"][-1]["tcp_end"], atol=1e-6)


def test_play_refuses_an_unknown_code_a_head_without_u_and_a_head_of_another_extractor(heads, monkeypatch, capsys):
    workspace, root = heads
    code, _, err = run_cli(monkeypatch, capsys, "play", workspace.root, "--head", root / "with_u", "--codes", "17,300")
    assert code == 1 and err.strip() == "error: --codes: '300' is not a universal action; codes are 0 to 255, comma-separated"
    code, _, err = run_cli(monkeypatch, capsys, "play", workspace.root, "--head", root / "without_u", "--codes", "17")
    assert code == 1 and "trained with --no-universal-action: it ignores u*, so codes cannot steer it" in err
    metadata = root / "with_u" / "airbot_abs_joint.json"
    original = metadata.read_text()
    tampered = json.loads(original)
    tampered["extractor"]["weights_sha256"] = "0" * 64
    metadata.write_text(json.dumps(tampered))
    try:
        code, _, err = run_cli(monkeypatch, capsys, "play", workspace.root, "--head", root / "with_u", "--codes", "17")
    finally:
        metadata.write_text(original)
    assert code == 1 and len(err.strip().splitlines()) == 1 and "was trained on extractor uniact-mini-random (000000000000)" in err


def test_direction_angles_compare_displacements_and_ignore_ones_that_barely_moved():
    from uniact_adapt.play import direction_angle_deg

    assert direction_angle_deg([0.02, 0, 0], [0.05, 0.0, 0.0]) == pytest.approx(0.0)
    assert direction_angle_deg([0.02, 0, 0], [0, 0.03, 0]) == pytest.approx(90.0)
    assert direction_angle_deg([0.02, 0, 0], [0.001, 0, 0]) is None


def test_explore_plays_each_code_on_every_robot_from_the_same_start(tmp_path, monkeypatch, capsys):
    """Two of uniact-mini's pretraining heads (Panda, Z1), two codes, two steps each."""
    from PIL import Image

    from uniact_adapt.play import direction_angle_deg

    out = tmp_path / "explore"
    args = ["explore", "--robots", "panda,z1", "--codes", "3,100", "--steps-per-code", "2", "--out", out, "--json"]
    code, stdout, err = run_cli(monkeypatch, capsys, *args)
    assert code == 0, err
    report = json.loads(stdout)
    assert report["robots"] == ["panda_abs_joint", "z1_abs_joint"] and report["codes"] == [3, 100]
    for played in ("3", "100"):
        moved = report["displacement"][played]
        angle = direction_angle_deg(moved["panda_abs_joint"], moved["z1_abs_joint"])
        assert report["consistent"][played] == (angle is not None and angle <= 45.0)
    assert report["consistent_fraction"] == sum(report["consistent"].values()) / 2
    sheet = np.asarray(Image.open(report["contact_sheet"]))
    assert sheet.shape[0] % 2 == 0 and sheet.shape[1] % 2 == 0 and sheet.any()
    code, _, err = run_cli(monkeypatch, capsys, "explore", "--robots", "panda,airbot", "--codes", "3", "--out", tmp_path / "x")
    assert code == 1 and "holds no head of robot 'airbot'; it holds kuka_iiwa_abs_eef" in err
    code, _, err = run_cli(monkeypatch, capsys, "explore", "--robots", "panda", "--codes", "3", "--out", tmp_path / "y")
    assert code == 1 and "at least two" in err
