"""Robot spec, head config and URDF checks: bad values are refused naming the file and field."""

from __future__ import annotations

import copy

import pytest
import yaml

from uniact_adapt.config import load_model, parse_model
from uniact_adapt.errors import ConfigError
from uniact_adapt.heads.config import HeadConfig
from uniact_adapt.robot.spec import GripperSpec, Intrinsics, RobotSpec
from uniact_adapt.robot.urdf import check_spec_against_urdf, read_urdf, resolve_urdf
from uniact_adapt.templates import template_dir, template_names


@pytest.fixture()
def airbot_data() -> dict:
    return yaml.safe_load((template_dir("airbot") / "robot.yaml").read_text())


def refused(data: dict) -> str:
    with pytest.raises(ConfigError) as error:
        parse_model(RobotSpec, data, "robot.yaml")
    return str(error.value)


def test_every_template_parses_and_matches_its_urdf():
    assert {"airbot", "airbot_bimanual", "panda", "z1"} <= set(template_names())
    for name in template_names():
        spec = load_model(RobotSpec, template_dir(name) / "robot.yaml")
        check_spec_against_urdf(spec, read_urdf(resolve_urdf(spec.urdf, template_dir(name))))


@pytest.mark.parametrize(
    ("edit", "field", "words"),
    [
        (lambda d: d["arms"][0].update(home=[9.0] * 6), "arms[0]", "home 9.0 is outside"),
        (lambda d: d["arms"][0].update(lower=list(d["arms"][0]["upper"])), "arms[0]", "not below upper"),
        (lambda d: d["arms"][0].update(max_speed=[1.0] * 5), "arms[0]", "5 values for 6 joints"),
        (lambda d: d["arms"][0].update(max_speed=[0.0] * 6), "arms[0]", "must be positive"),
        (lambda d: d["cameras"][0].update(width=-3), "cameras[0].width", "greater than 0"),
        (lambda d: d["cameras"][0].update(look_at=d["cameras"][0]["position"]), "cameras[0]", "view direction"),
        (lambda d: d.update(control_rate="20"), "control_rate", "unknown field"),
        (lambda d: d["arms"][0]["gripper"].update(open=[0.0, 0.0]), "arms[0].gripper", "could not move"),
        (lambda d: d.update(arms=[]), "arms", "at least 1"),
    ],
)
def test_invalid_spec_names_field_and_problem(airbot_data, edit, field, words):
    data = copy.deepcopy(airbot_data)
    edit(data)
    message = refused(data)
    assert message.startswith(f"robot.yaml: {field}") and words in message and "\n" not in message


@pytest.mark.parametrize(
    ("edit", "field", "words"),
    [
        (lambda d: d["arms"][0]["joints"].__setitem__(2, "joint9"), "arms[0].joints[2]", "no joint 'joint9'"),
        (lambda d: d["arms"][0]["joints"].__setitem__(0, "gripper_mount"), "arms[0].joints[0]", "is fixed"),
        (lambda d: d["arms"][0].update(tcp_frame="tool0"), "arms[0].tcp_frame", "'tool0'"),
        (lambda d: d["arms"][0]["upper"].__setitem__(1, 1.0), "arms[0].lower/upper[1]", "exceed the URDF"),
        (lambda d: d["arms"][0]["gripper"]["joints"].__setitem__(1, "finger_x"), "arms[0].gripper.joints[1]", "no joint"),
        (lambda d: d["arms"][0]["gripper"].update(open=[0.05, 0.036]), "arms[0].gripper.open[0]", "outside"),
        (lambda d: d["cameras"][1].update(frame="hand"), "cameras[1].frame", "'hand'"),
    ],
)
def test_spec_checked_against_urdf(airbot_data, edit, field, words):
    data = copy.deepcopy(airbot_data)
    edit(data)
    spec = parse_model(RobotSpec, data, "robot.yaml")
    urdf = read_urdf(resolve_urdf(spec.urdf, template_dir("airbot")))
    with pytest.raises(ConfigError) as error:
        check_spec_against_urdf(spec, urdf)
    assert str(error.value).startswith(f"robot.yaml: {field}") and words in str(error.value)


def test_unparseable_urdf_is_refused(tmp_path):
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/></joint></robot>")
    with pytest.raises(ConfigError, match="broken.urdf"):
        read_urdf(broken)
    with pytest.raises(ConfigError, match="not found"):
        read_urdf(tmp_path / "missing.urdf")


def test_package_urdf_references_resolve():
    assert resolve_urdf("pybullet_data://franka_panda/panda.urdf", ".").is_file()
    assert resolve_urdf("example-robot-data://z1_description/urdf/z1.urdf", ".").is_file()
    with pytest.raises(ConfigError, match="unknown scheme 'http'"):
        resolve_urdf("http://example.com/robot.urdf", ".")


def test_gripper_mapping_is_linear_and_clipped():
    gripper = GripperSpec(joints=["a", "b"], open=[0.04, -1.0], closed=[0.0, 0.0])
    assert gripper.joint_positions(1.0) == [0.04, -1.0]
    assert gripper.joint_positions(0.25) == pytest.approx([0.01, -0.25])
    assert gripper.joint_positions(7.0) == [0.04, -1.0]
    assert gripper.opening([0.02, -0.5]) == pytest.approx(0.5)


def test_intrinsics_from_field_of_view():
    intrinsics = Intrinsics.from_vertical_fov(90.0, 200, 100)
    assert intrinsics.fy == pytest.approx(50.0) and intrinsics.cx == 100.0


def test_head_config_validation():
    with pytest.raises(ConfigError, match="head.yaml: type: 'transformer' is not allowed"):
        parse_model(HeadConfig, {"type": "transformer"}, "head.yaml")
    with pytest.raises(ConfigError, match="not divisible"):
        parse_model(HeadConfig, {"act": {"d_model": 100}}, "head.yaml")
    with pytest.raises(ConfigError, match="head.yaml: backbone_cameras: .* listed twice"):
        parse_model(HeadConfig, {"backbone_cameras": ["primary", "primary"]}, "head.yaml")


def test_yaml_syntax_error_names_the_line(tmp_path):
    bad = tmp_path / "robot.yaml"
    bad.write_text("name: airbot\narms: [\n")
    with pytest.raises(ConfigError, match=r"robot.yaml: line \d+: not valid YAML"):
        load_model(RobotSpec, bad)
