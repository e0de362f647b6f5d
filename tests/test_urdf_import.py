"""`new-robot --urdf` with URDFs as they come: meshes by package:// or relative paths copied into a
self-contained workspace, and a URDF that does not parse refused with its parser's reason."""

from __future__ import annotations

import math
import os
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from PIL import Image
from test_new_robot import run_cli

import uniact_adapt.robot.urdf as urdf_module
from uniact_adapt.errors import UniactError
from uniact_adapt.robot.urdf import captured_c_output, parse_urdf_xml, read_urdf, resolve_urdf
from uniact_adapt.scaffold import UrdfArm, new_robot
from uniact_adapt.workspace import load_workspace

TRIANGLE_STL = """solid triangle
facet normal 0 0 1
 outer loop
  vertex 0 0 0
  vertex 0.05 0 0
  vertex 0 0.05 0
 endloop
endfacet
endsolid triangle
"""
TRIANGLE_OBJ = "mtllib link.mtl\nv 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl skin\nf 1/1 2/2 3/3\n"
INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'


def two_joint_urdf(base_mesh: str, arm_visual: str, arm_collision: str) -> str:
    def mesh(filename: str) -> str:
        return f'<geometry><mesh filename="{filename}"/></geometry>'

    return f"""<?xml version="1.0"?>
<robot name="tiny">
  <!-- a base, an arm link and a tool frame -->
  <link name="base"><visual>{mesh(base_mesh)}</visual><collision>{mesh(base_mesh)}</collision>{INERTIAL}</link>
  <link name="arm"><visual>{mesh(arm_visual)}</visual><collision>{mesh(arm_collision)}</collision>{INERTIAL}</link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="arm"/><child link="tool"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="10" velocity="1"/></joint>
</robot>
"""


def write_ros_packages(root: Path) -> Path:
    """A ROS layout: tinypkg/urdf/tiny.urdf with meshes in tinypkg/meshes (an OBJ with its material
    and texture), and a collision mesh in a second package found through ROS_PACKAGE_PATH."""
    meshes = root / "src" / "tinypkg" / "meshes"
    (meshes / "arm" / "textures").mkdir(parents=True)
    (meshes / "base.stl").write_text(TRIANGLE_STL)
    (meshes / "arm" / "link.obj").write_text(TRIANGLE_OBJ)
    (meshes / "arm" / "link.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd textures/skin.png\n")
    Image.new("RGB", (2, 2), "red").save(meshes / "arm" / "textures" / "skin.png")
    other = root / "elsewhere" / "otherpkg" / "meshes"
    other.mkdir(parents=True)
    (other / "hull.stl").write_text(TRIANGLE_STL)
    urdf = root / "src" / "tinypkg" / "urdf" / "tiny.urdf"
    urdf.parent.mkdir()
    urdf.write_text(two_joint_urdf("package://tinypkg/meshes/base.stl", "../meshes/arm/link.obj", "package://otherpkg/meshes/hull.stl"))
    return urdf


def move_workspace(folder: Path, to: Path) -> Path:
    """The workspace alone, somewhere else: the folder new-robot wrote is gone."""
    shutil.copytree(folder, to)
    shutil.rmtree(folder)
    return to


def assert_loads_from_inside(workspace_dir: Path, visuals: int) -> None:
    """Both simulators load the workspace's URDF with every mesh taken from inside the workspace."""
    workspace = load_workspace(workspace_dir)  # Pinocchio and PyBullet, joints and frames checked
    urdf = workspace.urdf_path
    assert not Path(workspace.robot.urdf).is_absolute() and urdf.is_relative_to(workspace_dir.resolve())
    model = pin.buildModelFromUrdf(str(urdf))
    # Pinocchio reads relative mesh paths against its package_dirs: the URDF's folder.
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL, package_dirs=[str(urdf.parent)])
    assert geometry.ngeoms == visuals
    assert all(Path(g.meshPath).resolve().is_relative_to(workspace_dir.resolve()) for g in geometry.geometryObjects)
    with captured_c_output():
        import pybullet as p

        client = p.connect(p.DIRECT)
        try:
            body = p.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
            shapes = p.getVisualShapeData(body, physicsClientId=client)
            mesh_files = [Path(shape[4].decode()) for shape in shapes if shape[4]]  # primitives have no file
        finally:
            p.disconnect(client)
    assert {file.resolve() for file in mesh_files} == {Path(g.meshPath).resolve() for g in geometry.geometryObjects}


def test_package_and_relative_meshes_make_a_self_contained_workspace(tmp_path, monkeypatch):
    source = write_ros_packages(tmp_path)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "elsewhere"))
    folder = new_robot("tiny", urdf=UrdfArm(source, "tool", ["j1", "j2"], []), out=tmp_path / "tiny")
    assert yaml.safe_load((folder / "robot.yaml").read_text())["urdf"] == "urdf/tiny.urdf"
    assert "| `urdf/` | the robot's URDF (`urdf/tiny.urdf`) and every mesh" in (folder / "README.md").read_text()
    text = (folder / "urdf" / "tiny.urdf").read_text()
    assert "<!-- a base, an arm link and a tool frame -->" in text  # the copy keeps the user's comments
    copied = ET.fromstring(text)
    filenames = [mesh.get("filename") for mesh in copied.iter("mesh")]
    assert len(filenames) == 4 and all(name.startswith("meshes/") and ".." not in name for name in filenames)
    obj = folder / "urdf" / filenames[2]
    assert obj.read_text() == TRIANGLE_OBJ  # the OBJ's material and texture keep their place beside it
    assert (obj.parent / "link.mtl").is_file() and (obj.parent / "textures" / "skin.png").is_file()

    shutil.rmtree(tmp_path / "src")  # the user's files are gone: the workspace does not need them
    shutil.rmtree(tmp_path / "elsewhere")
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    assert_loads_from_inside(move_workspace(folder, tmp_path / "moved" / "tiny"), visuals=2)


# Arms as example-robot-data and pybullet_data ship them: relative mesh paths (kuka_iiwa),
# package:// with the package beside the URDF (xarm6) and package://example-robot-data/robots/...
# with DAE visuals (ur5).
SHIPPED_ARMS = {
    "kuka": ("pybullet_data://kuka_iiwa/model.urdf", "lbr_iiwa_link_7", [f"lbr_iiwa_joint_{i}" for i in range(1, 8)], 8),
    "xarm": ("pybullet_data://xarm/xarm6_robot.urdf", "link6", [f"joint{i}" for i in range(1, 7)], 7),
    "ur5": (
        "example-robot-data://ur_description/urdf/ur5_robot.urdf",
        "tool0",
        ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"],
        7,
    ),
}


@pytest.mark.parametrize("name", SHIPPED_ARMS)
def test_shipped_arm_workspace_loads_on_its_own(tmp_path, name):
    reference, tcp, joints, visuals = SHIPPED_ARMS[name]
    folder = new_robot(name, urdf=UrdfArm(resolve_urdf(reference, "."), tcp, joints, []), out=tmp_path / name)
    text = (folder / "urdf" / f"{name}.urdf").read_text()
    assert "package://" not in text and str(Path.home()) not in text and "site-packages" not in text
    assert_loads_from_inside(move_workspace(folder, tmp_path / "moved" / name), visuals)


def test_force_replaces_the_copied_urdf_and_keeps_user_data(tmp_path):
    source = tmp_path / "arm" / "tiny.urdf"
    source.parent.mkdir()
    for mesh in ("old.stl", "new.stl"):
        (source.parent / mesh).write_text(TRIANGLE_STL)
    source.write_text(two_joint_urdf("old.stl", "old.stl", "old.stl"))
    arm = UrdfArm(source, "tool", ["j1", "j2"], [])
    folder = new_robot("tiny", urdf=arm, out=tmp_path / "tiny")
    (folder / "demos").mkdir()
    source.write_text(two_joint_urdf("new.stl", "new.stl", "new.stl"))
    new_robot("tiny", urdf=arm, out=folder, force=True)
    assert [p.name for p in (folder / "urdf" / "meshes").iterdir()] == ["new.stl"]  # the old copy is gone
    assert (folder / "demos").is_dir() and sorted(p.name for p in tmp_path.iterdir()) == ["arm", "tiny"]


def test_an_arm_that_cannot_point_down_is_placed_without_an_ik_search(tmp_path, monkeypatch):
    """The two-joint arm's TCP never points down: new-robot says the task cannot run yet, and
    finds that out from its posture samples, not by running the top-down IK from every start."""
    from uniact_adapt.sim.tasks import reach

    def no_ik(*args, **kwargs):
        raise AssertionError("the top-down IK ran for an arm that cannot point down")

    monkeypatch.setattr(reach._TopDownSolver, "solve", no_ik)
    source = tmp_path / "tiny.urdf"
    source.write_text(two_joint_urdf("base.stl", "base.stl", "base.stl"))
    (tmp_path / "base.stl").write_text(TRIANGLE_STL)
    folder = new_robot("tiny", urdf=UrdfArm(source, "tool", ["j1", "j2"], []), out=tmp_path / "tiny")
    assert yaml.safe_load((folder / "robot.yaml").read_text())["arms"][0]["home"] == [0.0, 0.0]  # the zero posture kept


def test_a_joint_without_an_effort_limit_borrows_the_strongest_and_robot_yaml_says_so(tmp_path):
    source = tmp_path / "tiny.urdf"
    j1 = '<joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>\n    <limit lower="-1.5" upper="1.5" effort="10" velocity="1"/></joint>'
    assert j1 in two_joint_urdf("base.stl", "base.stl", "base.stl")
    no_limit = '<joint name="j1" type="continuous"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/></joint>'
    source.write_text(two_joint_urdf("base.stl", "base.stl", "base.stl").replace(j1, no_limit))
    (tmp_path / "base.stl").write_text(TRIANGLE_STL)
    folder = new_robot("tiny", urdf=UrdfArm(source, "tool", ["j1", "j2"], []), out=tmp_path / "tiny")
    header = (folder / "robot.yaml").read_text()
    assert "# Joints j1 have no effort limit in the URDF; that copy gives them 10, the strongest arm joint's" in header
    copied = next(j for j in ET.parse(folder / "urdf" / "tiny.urdf").getroot().iter("joint") if j.get("name") == "j1")
    assert copied.find("limit").get("effort") == "10"


def test_rest_posture_holds_joints_no_arm_commands_and_is_checked_against_the_urdf(tmp_path):
    source = tmp_path / "tiny.urdf"
    source.write_text(two_joint_urdf("base.stl", "base.stl", "base.stl"))
    (tmp_path / "base.stl").write_text(TRIANGLE_STL)
    folder = new_robot("tiny", urdf=UrdfArm(source, "tool", ["j1"], [], rest_posture={"j2": 0.5}), out=tmp_path / "tiny")
    workspace = load_workspace(folder)
    assert workspace.robot.rest_posture == {"j2": 0.5}
    # The kinematic model holds j2 there too: the tool turns by 0.5 rad against j2 at 0.
    kinematics = workspace.kinematics()
    at_zero = kinematics.with_spec(workspace.robot.model_copy(update={"rest_posture": {}}))
    turn = kinematics.arms[0].fk([0.0])[1] @ at_zero.arms[0].fk([0.0])[1].T
    assert math.acos((np.trace(turn) - 1) / 2) == pytest.approx(0.5, abs=1e-6)

    for posture, words in (
        ({"j2": 3.0}, "rest_posture.j2: 3.0 is outside j2's limits [-1.5, 1.5]"),
        ({"j1": 0.1}, "rest_posture holds 'j1', which an arm or gripper commands"),
        ({"elbow": 0.1}, "rest_posture.elbow: no joint 'elbow' in tiny.urdf; movable joints: j1, j2"),
    ):
        with pytest.raises(UniactError, match=re.escape(words)):
            new_robot("tiny", urdf=UrdfArm(source, "tool", ["j1"], [], rest_posture=posture), out=tmp_path / "refused")
        assert not (tmp_path / "refused").exists()

    result = run_cli(
        "new-robot", "tiny", "--urdf", str(source), "--tcp-frame", "tool", "--arm-joints", "j1", "--rest-posture", "j2", cwd=tmp_path
    )
    assert result.returncode != 0 and "--rest-posture entry 'j2' is not JOINT=VALUE" in " ".join(result.stderr.split())


URDF_HEAD = '<?xml version="1.0"?>\n<robot name="r">\n'
LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ('  <link name="a">\n</robot>\n', "tiny.urdf: line 4, column 2: not valid XML (mismatched tag)"),
        (
            f'  <link name="a"/>\n  <joint name="j" type="revolute"><parent link="a"/><child link="nolink"/>{LIMIT}</joint>\n</robot>\n',
            "tiny.urdf: joint 'j': child link 'nolink' is not defined; links: a",
        ),
        # urdfdom's own reason, which it prints on fd 2, becomes the error's.
        (
            '  <link name="a"/><link name="b"/>\n  <joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>\n</robot>\n',
            "Pinocchio cannot parse this URDF (Joint [j] is of type REVOLUTE but it does not specify limits)",
        ),
        (
            '  <link name="a"><visual><geometry><mesh filename="package://nopkg/meshes/m.stl"/></geometry></visual></link>\n</robot>\n',
            "tiny.urdf: link 'a': file 'package://nopkg/meshes/m.stl' not found (package 'nopkg' not found: no folder of that name above",
        ),
    ],
    ids=["malformed-xml", "joint-to-missing-link", "no-limits", "missing-package"],
)
def test_broken_urdf_fails_with_its_reason_on_one_line(tmp_path, body, words):
    urdf = tmp_path / "in" / "tiny.urdf"
    urdf.parent.mkdir()
    urdf.write_text(URDF_HEAD + body)
    result = run_cli("new-robot", "bot", "--urdf", str(urdf), "--tcp-frame", "a", "--arm-joints", "j", cwd=tmp_path)
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("error: ") and words in result.stderr, result.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["in"]


def test_missing_relative_mesh_names_the_link_and_the_file(tmp_path):
    urdf = tmp_path / "tiny.urdf"
    urdf.write_text(two_joint_urdf("base.stl", "meshes/arm.stl", "meshes/arm.stl"))
    (tmp_path / "base.stl").write_text(TRIANGLE_STL)
    with pytest.raises(
        UniactError, match=f"tiny.urdf: link 'arm': file 'meshes/arm.stl' not found \\(looked for {tmp_path}/meshes/arm.stl\\)"
    ):
        new_robot("tiny", urdf=UrdfArm(urdf, "tool", ["j1", "j2"], []), out=tmp_path / "ws")
    assert not (tmp_path / "ws").exists()


def test_pybullet_refusal_quotes_what_pybullet_printed(tmp_path, monkeypatch):
    (tmp_path / "shape.xyz").write_text("not a mesh")
    urdf = tmp_path / "tiny.urdf"
    urdf.write_text(two_joint_urdf("shape.xyz", "shape.xyz", "shape.xyz"))
    with pytest.raises(UniactError, match="mesh 'shape.xyz' is not one of the formats both simulators load: .stl, .obj, .dae"):
        read_urdf(urdf)
    monkeypatch.setattr(urdf_module, "MESH_FORMATS", (".xyz",))  # past our check, PyBullet's refusal is quoted
    with pytest.raises(
        UniactError, match=r"tiny.urdf: PyBullet cannot load this URDF \(invalid mesh filename extension '.xyz'; Could not parse visual"
    ):
        read_urdf(urdf)


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ("<link name='a'/>", "the root element is <robt>; a URDF's is <robot>"),
        ("<link name='a'/><link name='a'/>", "link 'a': is defined twice"),
        ("<link name='a'/><link name='b'/>", "links a, b have no parent joint; a URDF's links form one tree with one root"),
        (
            "<link name='a'/><link name='b'/><joint name='j' type='hinge'><parent link='a'/><child link='b'/></joint>",
            "joint 'j': type 'hinge' is not one of: revolute, continuous",
        ),
        (
            "<link name='a'/><link name='b'/><link name='c'/><joint name='j' type='fixed'><parent link='a'/><child link='c'/></joint>"
            "<joint name='k' type='fixed'><parent link='b'/><child link='c'/></joint>",
            "joint 'k': link 'c' is already the child of joint 'j'; a link has one parent",
        ),
    ],
)
def test_urdf_structure_errors(tmp_path, body, words):
    urdf = tmp_path / "r.urdf"
    tag = "robt" if "root element" in words else "robot"
    urdf.write_text(f"<{tag} name='r'>{body}</{tag}>")
    with pytest.raises(UniactError, match=f"^{urdf}: .*") as error:
        parse_urdf_xml(urdf)
    assert words in str(error.value)


def test_captured_output_restores_the_terminal(capfd):
    with captured_c_output() as printed:
        os.write(2, b"Error:   from C\n")
    os.write(2, b"after\n")
    assert printed.text == "Error:   from C\n" and capfd.readouterr().err == "after\n"
    assert urdf_module.urdfdom_reason(printed.text) == "from C"
