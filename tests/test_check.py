"""`uniact-adapt check`: through the installed command, on the AIRBOT template workspace as it comes
and with its object region moved beyond the arm's reach."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

from uniact_adapt.check import REGION_COLOURS, check_workspace
from uniact_adapt.scaffold import new_robot
from uniact_adapt.templates import load_template
from uniact_adapt.workspace import load_workspace

CLI = [sys.executable, "-m", "uniact_adapt_cli.main"]


def run_check(workspace: Path, *args: str, seeds: int = 2) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    return subprocess.run(
        [*CLI, "check", str(workspace), "--seeds", str(seeds), *args], capture_output=True, text=True, env=env, timeout=600
    )


def test_check_reports_a_ready_workspace(tmp_path):
    workspace = new_robot("airbot", out=tmp_path / "airbot")
    result = run_check(workspace, "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)

    assert report["ok"] is True and report["task"] == "stack_cube" and report["task_verdict"] == "ok"
    assert report["tasks"]["stack_cube"] == "ok"
    assert "needs 2 arm(s)" in report["tasks"]["transport_pen"]
    assert set(report["tasks"]) >= {"stack_cube", "transport_pen", "lift", "pick_place"}
    assert report["expert"]["successes"] == 2 and report["expert"]["seeds"] == 2
    # Under the DART noise new-robot writes, the expert still succeeds: collect will keep its attempts.
    assert report["expert"]["dart_noise"] == 0.01 and report["expert"]["dart_successes"] == 2

    (arm,) = report["arms"]
    assert arm["region_source"] == "task.yaml" and arm["region"] == {"x": [0.2, 0.36], "y": [-0.12, 0.12]}
    assert arm["computed_region"] is not None and arm["reach"] > 0.3
    assert arm["ik_success"] == 1.0 and arm["ik_tried"] == 75
    # Two fingers of 36 mm stroke each: 72 mm between the fingertips when open.
    assert arm["gripper"]["kind"] == "prismatic_fingers" and abs(arm["gripper"]["opening_mm"] - 72.0) < 1.0
    assert report["advice"] == [] and report["touching_at_home"] == []

    spec = load_template("airbot")[0]
    assert set(report["images"]) == set(spec.camera_names)
    for camera in spec.cameras:
        path = Path(report["images"][camera.name])
        assert path == workspace / "check" / f"check-{camera.name}.png"
        pixels = np.asarray(Image.open(path).convert("RGB"))
        assert pixels.shape == (camera.height, camera.width, 3)
        # The region's outline is drawn in a colour the rendered scene has nowhere else.
        assert (pixels == REGION_COLOURS[0]).all(axis=-1).sum() > 20
    assert not [p for p in (workspace / "check").iterdir() if p.name.startswith(".")]  # no temporary file left


def test_check_advises_on_a_region_out_of_reach(tmp_path):
    workspace = new_robot("airbot", out=tmp_path / "airbot")
    task_file = workspace / "task.yaml"
    task = yaml.safe_load(task_file.read_text())
    task["object_region"] = {"x": [1.0, 1.1], "y": [-0.06, 0.06]}  # beyond the 0.88 m of the AIRBOT's links
    task_file.write_text(yaml.safe_dump(task))

    result = run_check(workspace, "--out", str(tmp_path / "views"), seeds=1)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "IK success over it: 0% of 75" in result.stdout
    assert "verdict: NOT ready" in result.stdout
    advice = [line for line in result.stdout.splitlines() if line.startswith("advice:")]
    assert any("object_region" in line and "computed one" in line for line in advice), result.stdout
    assert any("expert succeeds on 0/1" in line for line in advice), result.stdout
    assert (tmp_path / "views" / "check-primary.png").is_file()


def test_check_advises_a_lower_dart_noise_when_the_expert_fails_under_it(tmp_path):
    workspace = new_robot("airbot", out=tmp_path / "airbot")
    task_file = workspace / "task.yaml"
    task_file.write_text(yaml.safe_dump({**yaml.safe_load(task_file.read_text()), "dart_noise": 0.15}))
    result = run_check(workspace, seeds=1)
    assert result.returncode == 0, result.stdout + result.stderr  # the plain expert still succeeds
    assert "with task.yaml's DART noise (0.15 m): 0/1" in result.stdout
    assert any(line.startswith("advice:") and "dart_noise" in line for line in result.stdout.splitlines()), result.stdout


def test_check_of_a_refused_task_still_renders_the_views_and_names_the_tasks_that_run(tmp_path):
    workspace = new_robot("airbot", out=tmp_path / "airbot")
    task_file = workspace / "task.yaml"
    task = yaml.safe_load(task_file.read_text())
    task["task"] = "transport_pen"
    task_file.write_text(yaml.safe_dump(task))

    report = check_workspace(load_workspace(workspace), seeds=1, out=tmp_path / "views")
    assert not report.ok and report.expert is None
    assert "needs 2 arm(s)" in report.task_verdict
    assert any("cannot run" in line and "stack_cube" in line and "task.yaml task" in line for line in report.advice), report.advice
    pixels = np.asarray(Image.open(report.images["primary"]).convert("RGB"))
    assert (pixels == REGION_COLOURS[0]).all(axis=-1).sum() > 20


def test_check_names_the_links_that_rest_on_the_table_at_home(tmp_path):
    # The AIRBOT sunk 13 cm into its table: its first links, moved by joints, go through the top.
    workspace = new_robot("airbot", out=tmp_path / "airbot")
    robot_file = workspace / "robot.yaml"
    robot = yaml.safe_load(robot_file.read_text())
    robot["base_pose"] = {"xyz": [0.0, 0.0, -0.13], "rpy": [0.0, 0.0, 0.0]}
    robot_file.write_text(yaml.safe_dump(robot))

    report = check_workspace(load_workspace(workspace), seeds=1, out=tmp_path / "views")
    assert {"link1", "link2"} <= set(report.touching_at_home), report.touching_at_home
    assert "base_link" not in report.touching_at_home  # the base stands on the table by design
    assert any(line.startswith("at home, ") and "rest_posture" in line and "base_pose" in line for line in report.advice), report.advice
    assert "touching the table or an object at home: " in report.summary()
