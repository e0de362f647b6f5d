"""An arm no template covers, through the installed command as a user runs it: the SO-101 of
example-robot-data (five arm joints, one revolute jaw against a fixed one) from its URDF,
`new-robot --urdf` → `check` → `collect 2` → `train` (a few steps) → `eval 2`, with what each
stage must have done for the next to work."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from uniact_adapt.robot.collision_parts import PARTS_SUFFIX
from uniact_adapt.robot.mesh_files import read_triangles
from uniact_adapt.robot.render_meshes import MAX_TRIANGLES
from uniact_adapt.robot.tcp_convention import (
    FIXED_JAW_TO_TCP,
    ONE_JAW_CLEARANCE,
    fingertip_depth,
    fixed_jaw_face,
)
from uniact_adapt.robot.urdf import resolve_urdf
from uniact_adapt.sim.env import robot_geometry
from uniact_adapt.sim.tasks import get_task
from uniact_adapt.sim.tasks.placement import BASE_HEIGHTS
from uniact_adapt.workspace import TASK_FILE, load_workspace

SO101_URDF = "example-robot-data://so_arm_description/urdf/so101.urdf"
SO101_JOINTS = "shoulder_pan,shoulder_lift,elbow_flex,wrist_flex,wrist_roll"


def uniact(*args: str, timeout: float = 900) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    done = subprocess.run([sys.executable, "-m", "uniact_adapt_cli.main", *args], capture_output=True, text=True, env=env, timeout=timeout)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def last_json(done: subprocess.CompletedProcess) -> dict:
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def so101(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("own_robot") / "so101"
    uniact(
        "new-robot",
        "so101",
        "--interface",
        "abs_joint",
        "--urdf",
        str(resolve_urdf(SO101_URDF, ".")),
        "--tcp-frame",
        "gripper_frame_link",
        "--arm-joints",
        SO101_JOINTS,
        "--gripper-joints",
        "gripper",
        "--out",
        str(folder),
    )
    return folder


def test_new_robot_brings_the_arm_to_the_table(so101):
    """The SO-101's zero posture stretches it out flat and its tool frame marks the fixed jaw's tip.
    new-robot puts the TCP, in a frame added to the workspace's URDF copy, FIXED_JAW_TO_TCP from
    the fixed jaw's face toward the moving jaw and ONE_JAW_CLEARANCE short of the fingertips; finds
    a home pointing it straight down at the transfer height, on a pedestal if it must; splits the
    gripper's collision meshes into convex parts and draws light copies of its heavy visual meshes;
    writes a region that holds stack_cube, a primary camera looking at that region and a wrist
    camera in the TCP frame."""
    workspace = load_workspace(so101)
    spec = workspace.robot
    arm = spec.arms[0]
    assert spec.base_pose.xyz[2] in BASE_HEIGHTS and arm.gripper.kind == "revolute_jaws"
    assert arm.tcp_frame == "gripper_frame_link_uniact_tcp"
    assert fixed_jaw_face(workspace.urdf_path, spec) == pytest.approx(-FIXED_JAW_TO_TCP, abs=1e-4)
    assert fingertip_depth(workspace.urdf_path, spec) == pytest.approx(ONE_JAW_CLEARANCE, abs=1e-4)
    position, rotation = workspace.kinematics().arms[0].fk(np.asarray(arm.home))
    assert rotation[:, 2] @ np.array([0.0, 0.0, -1.0]) > 0.999
    assert position[2] + spec.base_pose.xyz[2] == pytest.approx(0.12, abs=1e-3)  # the transfer height above the table
    urdf = workspace.urdf_path.read_text()
    # The wrist with the fixed jaw, its servo and the moving jaw collide as convex parts, and the
    # CAD meshes (up to 56k triangles each) are drawn from light copies.
    assert urdf.count(PARTS_SUFFIX) == 3 and "meshes/wrist_roll_follower_so101_v1_render.obj" in urdf
    light = read_triangles(workspace.urdf_path.parent / "meshes" / "wrist_roll_follower_so101_v1_render.obj")
    assert 100 < len(light) <= MAX_TRIANGLES
    parts = (workspace.urdf_path.parent / "meshes" / f"wrist_roll_follower_so101_v1{PARTS_SUFFIX}").read_text()
    assert parts.count("\no ") + parts.startswith("o ") > 1
    region = workspace.task.object_region
    short, long = sorted((region.x[1] - region.x[0], region.y[1] - region.y[0]))
    assert short >= 0.06 and long >= 0.2, region
    get_task("stack_cube", robot_geometry(spec, workspace.kinematics(), workspace.task))
    primary, wrist = spec.cameras
    assert primary.look_at[:2] == pytest.approx([sum(region.x) / 2, sum(region.y) / 2], abs=1e-3)
    assert (wrist.name, wrist.frame) == ("wrist", arm.tcp_frame) and workspace.head.backbone_cameras == ["primary", "wrist"]


def test_check_collect_train_eval(so101, tmp_path):
    report = last_json(uniact("check", str(so101), "--seeds", "2", "--json"))
    assert report["ok"] is True and report["task_verdict"] == "ok" and report["expert"]["successes"] == 2
    assert report["arms"][0]["gripper"]["kind"] == "revolute_jaws" and report["arms"][0]["ik_success"] == 1.0

    demos = tmp_path / "demos"
    collected = last_json(uniact("collect", str(so101), "--episodes", "2", "--out", str(demos), "--json"))
    # collect applies task.yaml's DART noise, as check did: the seeds check saw fail under it are the ones it skipped.
    kept = [episode["seed"] for episode in json.loads((demos / "meta" / "uniact.json").read_text())["episodes"]]
    assert collected["episodes"] == 2 and collected["attempts"] == kept[-1] + 1
    assert report["expert"]["dart_noise"] == 0.01 and not set(kept) & set(report["expert"]["dart_failed_seeds"])
    assert set(range(2)) - set(report["expert"]["dart_failed_seeds"]) <= set(kept)

    heads = tmp_path / "heads"
    training = uniact(
        "train", str(so101), "--dataset", str(demos), "--out", str(heads), "--extractor", "uniact-mini-random", "--steps", "3", "--json"
    )
    assert "Warning" not in training.stderr, training.stderr  # third-party warnings the user cannot act on are silenced
    trained = last_json(training)
    assert trained["steps_run"] == 3 and trained["episodes"] == 2 and np.isfinite(trained["train_loss"])

    task = yaml.safe_load((so101 / TASK_FILE).read_text())
    (so101 / TASK_FILE).write_text(yaml.safe_dump({**task, "max_steps": 5}))
    evaluation = uniact("eval", str(so101), "--head", str(heads), "--episodes", "2", "--json")
    assert "Warning" not in evaluation.stderr, evaluation.stderr
    evaluated = last_json(evaluation)
    assert evaluated["episodes"] == 2 and evaluated["refused_steps"] == 0
    episodes = json.loads(Path(evaluated["results_file"]).read_text())["per_episode"]
    assert len(episodes) == 2 and all(1 <= e["steps"] <= 5 for e in episodes)
