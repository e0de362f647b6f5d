"""`uniact-adapt new-robot`, `robots`, `interfaces`: through the installed command, as a user runs them."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from uniact_adapt.errors import UniactError
from uniact_adapt.robot.spec import CameraSpec
from uniact_adapt.robot.urdf import resolve_urdf
from uniact_adapt.scaffold import cameras_for_region, new_robot
from uniact_adapt.sim.task_config import RegionConfig
from uniact_adapt.templates import load_template
from uniact_adapt.workspace import load_workspace

CLI = [sys.executable, "-m", "uniact_adapt_cli.main"]
Z1_URDF = "example-robot-data://z1_description/urdf/z1.urdf"
WORKSPACE_FILES = {"robot.yaml", "head.yaml", "task.yaml", "features.yaml", "README.md"}


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    return subprocess.run([*CLI, *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=120)


@pytest.mark.parametrize("interface", ["abs_joint", "rel_joint", "abs_eef", "rel_eef"])
def test_airbot_workspace_for_each_interface(tmp_path, interface):
    folder = new_robot("airbot", interface=interface, out=tmp_path / "airbot")
    assert WORKSPACE_FILES | {"airbot.urdf"} == {p.name for p in folder.iterdir()}
    workspace = load_workspace(folder)
    assert workspace.robot.interface == interface
    assert workspace.interface().action_names[-1] == "gripper"
    head = workspace.head  # the closed-loop MLP recipe
    assert head.type == "mlp" and head.backbone_cameras == ["primary", "wrist"] and head.use_proprio
    assert head.chunk_length == 16 and head.mlp.hidden_sizes == [512, 512] and head.default_execution == "ensemble"
    assert head.vision_backbone == "trained"  # what measured best (benchmarks/results/adaptation.json)
    assert workspace.task.task == "stack_cube"
    assert workspace.features.cameras == {"primary": "observation.images.primary", "wrist": "observation.images.wrist"}


def test_paper_mlp_recipe_is_the_official_head(tmp_path):
    head = load_workspace(new_robot("airbot", mlp_recipe="paper", out=tmp_path / "airbot")).head
    assert head.backbone_cameras == ["primary"] and not head.use_proprio
    assert head.chunk_length == 4 and head.mlp.hidden_sizes == [112] and head.default_execution == "replan"
    assert head.vision_backbone == "frozen"
    with pytest.raises(UniactError, match="--mlp-recipe.*closed_loop, paper"):
        new_robot("airbot", mlp_recipe="official", out=tmp_path / "other")
    assert not (tmp_path / "other").exists()


@pytest.mark.parametrize("interface", ["bimanual_abs_joint", "bimanual_rel_joint", "bimanual_abs_eef", "bimanual_rel_eef"])
def test_bimanual_workspace_with_act_head(tmp_path, interface):
    workspace = load_workspace(new_robot("airbot_bimanual", interface=interface, head="act", out=tmp_path / "bi"))
    assert workspace.head.type == "act" and workspace.head.use_proprio
    assert workspace.head.chunk_length == 16 and workspace.head.default_execution == "open_loop"
    assert workspace.head.vision_backbone == "frozen"  # the ACT head with a trained backbone is unmeasured
    assert workspace.head.extractor_camera == "top"
    assert workspace.head.backbone_cameras == ["top", "left_wrist", "right_wrist"]
    assert len(workspace.interface().action_names) in (14, 20)


def test_workspace_from_z1_urdf_through_the_cli(tmp_path):
    urdf = resolve_urdf(Z1_URDF, ".")
    joints = ",".join(f"joint{i}" for i in range(1, 7))
    result = run_cli(
        "new-robot",
        "z1arm",
        "--interface",
        "rel_eef",
        "--urdf",
        str(urdf),
        "--tcp-frame",
        "gripperStator",
        "--arm-joints",
        joints,
        "--gripper-joints",
        "jointGripper",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    workspace = load_workspace(tmp_path / "z1arm")
    arm = workspace.robot.arms[0]
    assert arm.joints == [f"joint{i}" for i in range(1, 7)] and arm.gripper.joints == ["jointGripper"]
    assert arm.lower[1] == 0.0 and arm.upper[1] == pytest.approx(2.96706, abs=1e-5)  # from the URDF
    assert arm.gripper.closed == [0.0] and arm.gripper.open == [pytest.approx(-1.5707)]
    assert workspace.robot.urdf == "urdf/z1arm.urdf"  # the workspace's own copy (tests/test_urdf_import.py)
    assert workspace.urdf_path == tmp_path / "z1arm" / "urdf" / "z1arm.urdf"


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["new-robot", "airbot", "--interface", "abs_jiont"], "unknown interface 'abs_jiont'; valid: abs_joint, rel_joint"),
        (
            ["new-robot", "bot", "--urdf", "missing.urdf", "--tcp-frame", "tcp", "--arm-joints", "joint1"],
            "missing.urdf: URDF file not found",
        ),
        (["new-robot", "bot", "--template", "airbot", "--interface", "bimanual_abs_joint"], "is for 2-arm robots"),
        (["new-robot", "bot"], "'bot' is not a template"),
        (["new-robot", "bot", "--template", "nosuch"], "unknown template 'nosuch'"),
    ],
)
def test_bad_input_fails_with_one_line_and_writes_nothing(tmp_path, args, words):
    result = run_cli(*args, cwd=tmp_path)
    assert result.returncode == 1
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("error: ") and words in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_unknown_joint_in_urdf_arm_fails_cleanly(tmp_path):
    urdf = resolve_urdf(Z1_URDF, ".")
    result = run_cli("new-robot", "z", "--urdf", str(urdf), "--tcp-frame", "gripperStator", "--arm-joints", "joint1,jointX", cwd=tmp_path)
    assert result.returncode == 1 and "no movable joint 'jointX'" in result.stderr and result.stderr.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_existing_folder_is_refused_unless_force(tmp_path):
    folder = new_robot("airbot", out=tmp_path / "airbot")
    (folder / "demos").mkdir()
    (folder / "robot.yaml").write_text("edited by hand")
    result = run_cli("new-robot", "airbot", "--out", str(folder), cwd=tmp_path)
    assert result.returncode == 1 and "already exists; pass --force" in result.stderr
    assert (folder / "robot.yaml").read_text() == "edited by hand"
    new_robot("airbot", interface="rel_eef", out=folder, force=True)
    assert load_workspace(folder).robot.interface == "rel_eef"
    assert (folder / "demos").is_dir()  # --force rewrites the workspace files, never the user's data
    assert sorted(p.name for p in tmp_path.iterdir()) == ["airbot"]  # no staging folders left


def test_failure_while_writing_leaves_no_files(tmp_path, monkeypatch):
    import uniact_adapt.scaffold as scaffold

    def broken_readme(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(scaffold, "_workspace_readme", broken_readme)
    with pytest.raises(UniactError, match=r"airbot: cannot write the workspace \(disk full: .*airbot\); choose another --out"):
        new_robot("airbot", out=tmp_path / "airbot")
    assert list(tmp_path.iterdir()) == []


def test_workspace_edits_are_validated_on_load(tmp_path):
    folder = new_robot("airbot", out=tmp_path / "airbot")
    head = yaml.safe_load((folder / "head.yaml").read_text())
    head["backbone_cameras"] = ["primary", "side"]
    (folder / "head.yaml").write_text(yaml.safe_dump(head))
    with pytest.raises(UniactError, match=r"head.yaml: backbone_cameras\[1\]: camera 'side' is not in robot.yaml"):
        load_workspace(folder)
    shutil.copy(folder / "airbot.urdf", tmp_path / "keep.urdf")
    (folder / "airbot.urdf").unlink()
    with pytest.raises(UniactError, match="URDF file not found"):
        load_workspace(folder)


def test_robots_and_interfaces_listings(tmp_path):
    robots = json.loads(run_cli("robots", "--json", cwd=tmp_path).stdout)
    names = {t["name"]: t for t in robots["templates"]}
    assert {"airbot", "airbot_bimanual", "panda", "z1"} <= set(names)
    assert names["airbot_bimanual"]["arms"] == 2
    listing = json.loads(run_cli("interfaces", "--json", cwd=tmp_path).stdout)
    by_name = {i["name"]: i for i in listing["interfaces"]}
    assert by_name["rel_eef"]["action_names"] == ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"]
    assert "6D" in by_name["abs_eef"]["rotation"] and "rotation vector" in by_name["rel_eef"]["rotation"]
    assert by_name["bimanual_abs_joint"]["action_dim"] == 14
    text = run_cli("interfaces", cwd=tmp_path).stdout
    assert "COMMANDED target" in text and "abs_joint (7 dims on airbot)" in text


def test_urdf_arm_cameras_frame_its_region_as_the_templates_do():
    """The cameras new-robot --urdf writes: for the AIRBOT's own region they land where its template
    puts them by hand, and for a base turned to face -y the view turns with it; the wrist camera
    rides in the TCP frame."""
    spec, task = load_template("airbot")
    primary, wrist = (CameraSpec(**c) for c in cameras_for_region(spec, task.object_region))
    template = {c.name: c for c in spec.cameras}
    assert np.allclose(primary.position, template["primary"].position, atol=0.015)
    assert np.allclose(primary.look_at, template["primary"].look_at, atol=0.015)
    assert (wrist.frame, wrist.position, wrist.look_at) == (spec.arms[0].tcp_frame, template["wrist"].position, template["wrist"].look_at)

    turned = CameraSpec(**cameras_for_region(spec, RegionConfig(x=[-0.12, 0.12], y=[-0.36, -0.2]))[0])
    offset = np.subtract(turned.position, turned.look_at)
    assert offset[1] < -0.3 and offset[0] > 0.2  # from the region's far side (-y), to its left (+x) as seen from the base
