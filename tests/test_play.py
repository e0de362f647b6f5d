"""`uniact-adapt play`: a chosen sequence of universal actions, decoded by a head in the scene."""

from __future__ import annotations

import io
import json
import re
import sys

import av
import numpy as np
import pytest
from conftest import SMALL_CAMERA_SIZE, small_workspace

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


def test_play_interactive_plays_the_typed_codes_repeats_on_enter_and_complains_about_bad_entries(heads, tmp_path, monkeypatch, capsys):
    from PIL import Image

    workspace, root = heads
    video, out = tmp_path / "play.mp4", tmp_path / "view"
    monkeypatch.setattr(sys, "stdin", io.StringIO("17\n\n42\nbogus\n300\nq\n"))
    args = ["play", workspace.root, "--head", root / "with_u", "--interactive", "--steps-per-code", "2", "--out", out]
    code, stdout, err = run_cli(monkeypatch, capsys, *args, "--video", video, "--json")
    assert code == 0, err
    *screen, last = stdout.splitlines()
    report = json.loads(last)
    assert [step["code"] for step in report["codes"]] == [17, 17, 42] and report["steps"] == 6
    assert report["video"] == str(video)
    with av.open(str(video)) as container:
        assert container.streams.video[0].frames == 6
    complaints = [line for line in screen if "is not a code" in line]
    assert len(complaints) == 2 and "'bogus'" in complaints[0] and "'300'" in complaints[1]
    # One pose line at the start and after each code, with the pose the report recorded.
    shown = [line for line in screen if re.search(r"(start|code +\d+): TCP", line)]
    assert len(shown) == 4 and all(f"view {out / 'play-current.png'}" in line for line in shown)
    for line, step in zip(shown[1:], report["codes"]):
        position, gripper = re.search(r"TCP \[(.*)\] m, gripper ([\d.]+)", line).groups()
        assert np.allclose([float(v) for v in position.split(",")], step["tcp_end"], atol=6e-4)
        assert float(gripper) == pytest.approx(step["gripper_end"], abs=6e-3)
    view = np.asarray(Image.open(out / "play-current.png"))
    assert view.shape == (SMALL_CAMERA_SIZE, SMALL_CAMERA_SIZE * len(workspace.head.cameras), 3) and view.any()


def test_play_interactive_ends_at_q_or_the_end_of_the_stream_and_plays_as_codes_does(heads, tmp_path):
    from PIL import Image

    from uniact_adapt.play import play_codes
    from uniact_adapt.play_interactive import play_interactive
    from uniact_adapt.policy import Policy

    workspace, root = heads
    policy = Policy.load(workspace.root, root / "with_u")
    view = tmp_path / "play-current.png"
    untouched = play_interactive(policy, io.StringIO("q\n"), io.StringIO(), tmp_path, video=tmp_path / "none.mp4")
    assert untouched.codes == [] and untouched.video is None and not (tmp_path / "none.mp4").exists()
    start_view = np.asarray(Image.open(view))
    screen = io.StringIO()
    typed = play_interactive(policy, io.StringIO("\n17\n42"), screen, tmp_path, steps_per_code=2)
    lines = screen.getvalue().splitlines(keepends=True)
    assert lines[-2].startswith("code  42: TCP") and lines[-1] == "code> \n"  # Ctrl-D leaves the terminal on a fresh line
    assert sum("no code to repeat yet" in line for line in lines) == 1
    assert not np.array_equal(np.asarray(Image.open(view)), start_view)  # the view after the last code
    listed = play_codes(policy, [17, 42], steps_per_code=2)
    assert typed.codes == listed.codes and typed.steps == 4 and typed.video is None


def test_play_takes_exactly_one_of_codes_and_interactive(heads, monkeypatch, capsys):
    workspace, root = heads
    for choice in (["--codes", "17", "--interactive"], []):
        code, _, err = run_cli(monkeypatch, capsys, "play", workspace.root, "--head", root / "with_u", *choice)
        assert code == 1 and err == "error: play: give exactly one of --codes CODES and --interactive\n"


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
