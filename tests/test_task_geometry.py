"""Tasks from the robot's geometry, not its name: object regions, refusals in numbers, gripper
kinds and openings, IK of arms with fewer than six joints."""

from __future__ import annotations

import math
import textwrap
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import template_kinematics

from uniact_adapt.errors import ConfigError, UniactError
from uniact_adapt.robot.gripper import closed_and_open, gripper_opening, jaw_joints
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import RobotSpec
from uniact_adapt.robot.tcp_convention import FINGERTIP_CLEARANCE, convention_rotation, fingertip_depth, needs_new_frame
from uniact_adapt.robot.urdf import read_urdf, resolve_urdf
from uniact_adapt.robot.urdf_import import borrow_missing_efforts, bound_continuous_joints
from uniact_adapt.scaffold import UrdfArm, new_robot
from uniact_adapt.sim.env import robot_geometry
from uniact_adapt.sim.task_config import RegionConfig
from uniact_adapt.sim.tasks import get_task
from uniact_adapt.sim.tasks.placement import _base_turns, down_pointing_side
from uniact_adapt.sim.tasks.reach import largest_rectangle
from uniact_adapt.templates import load_template, template_dir
from uniact_adapt.workspace import load_workspace

Z1_URDF = "example-robot-data://z1_description/urdf/z1.urdf"
SO101_URDF = "example-robot-data://so_arm_description/urdf/so101.urdf"


def test_largest_rectangle_spans_the_biggest_block():
    mask = np.zeros((6, 7), dtype=bool)
    mask[1:5, 2:6] = True  # 4 x 4 cells: spans 3 x 3
    mask[0, :] = True  # a one-cell strip alone spans nothing
    mask[3, 1] = False
    assert largest_rectangle(mask) == (0, 4, 2, 5)  # the strip extends the block by one row
    assert largest_rectangle(np.zeros((3, 3), dtype=bool)) is None


def airbot_geometry(**task_update):
    spec, task = load_template("airbot")
    return robot_geometry(spec, template_kinematics("airbot"), task.model_copy(update=task_update))


def test_a_gripper_too_small_for_the_objects_is_refused_in_millimetres():
    spec, task = load_template("airbot")
    narrow = spec.model_copy(
        update={"arms": [spec.arms[0].model_copy(update={"gripper": spec.arms[0].gripper.model_copy(update={"open": [0.01, 0.01]})})]}
    )
    kinematics = RobotKinematics(narrow, resolve_urdf(spec.urdf, template_dir("airbot")))
    assert gripper_opening(kinematics, 0) == pytest.approx(0.02, abs=1e-6)
    with pytest.raises(
        UniactError,
        match=r"task 'lift' cannot run on robot 'airbot': the gripper of arm 'arm' opens 20 mm, "
        r"the task's objects need 36 mm",
    ):
        get_task("lift", robot_geometry(narrow, kinematics, task))


def test_a_region_too_small_for_the_task_is_refused_with_its_size():
    small = airbot_geometry(object_region=RegionConfig(x=[0.25, 0.30], y=[-0.05, 0.05]))
    with pytest.raises(
        UniactError,
        match=r"the top-down object region of arm 'arm' is 0.05 x 0.10 m \(x 0.25..0.30, y -0.05..0.05\), "
        r"the task needs at least 0.14 x 0.20 m \(either way round\)",
    ):
        get_task("pick_place", small)
    assert get_task("lift", airbot_geometry()).region.x == (0.2, 0.36)  # task.yaml's region


def test_the_computed_airbot_region_covers_most_of_the_hand_tuned_one():
    region = airbot_geometry(object_region=None).region(0)
    assert region.x[0] <= 0.21 and region.x[1] >= 0.35 and region.y[0] <= -0.08 and region.y[1] >= 0.12, region


def z1_from_urdf(tmp_path, **changes):
    urdf = resolve_urdf(Z1_URDF, ".")
    arm = UrdfArm(urdf=urdf, tcp_frame="gripperStator", arm_joints=[f"joint{i}" for i in range(1, 7)], gripper_joints=["jointGripper"])
    return new_robot("z1arm", urdf=arm, out=tmp_path / "z1arm", **changes)


def test_a_raw_urdf_gets_the_tcp_convention_a_top_down_home_and_its_region(tmp_path):
    """The raw Z1 URDF: its gripper frame is turned to z = approach in a frame added to the
    workspace's copy, home points that down at the transfer height, and task.yaml gets the
    region computed from the arm's reach."""
    folder = z1_from_urdf(tmp_path)
    workspace = load_workspace(folder)
    arm = workspace.robot.arms[0]
    assert arm.tcp_frame == "gripperStator_uniact_tcp"
    assert 'link name="gripperStator_uniact_tcp"' in (folder / workspace.robot.urdf).read_text()
    position, rotation = workspace.kinematics().arms[0].fk(np.asarray(arm.home))
    assert rotation[:, 2] @ np.array([0.0, 0.0, -1.0]) > 0.999
    assert position[2] + workspace.robot.base_pose.xyz[2] == pytest.approx(0.12, abs=1e-3)
    region = workspace.task.object_region
    assert region is not None and region.x[1] - region.x[0] >= 0.10 and region.y[1] - region.y[0] >= 0.12
    assert get_task("stack_cube", robot_geometry(workspace.robot, workspace.kinematics(), workspace.task)).region.x == tuple(region.x)


def test_gripper_kind_is_inferred_from_the_urdf_and_checked(tmp_path):
    folder = z1_from_urdf(tmp_path)
    robot = yaml.safe_load((folder / "robot.yaml").read_text())
    assert robot["arms"][0]["gripper"]["kind"] == "revolute_jaws"
    robot["arms"][0]["gripper"]["kind"] = "prismatic_fingers"
    (folder / "robot.yaml").write_text(yaml.safe_dump(robot))
    with pytest.raises(
        ConfigError, match=r"arms\[0\].gripper.kind.*'prismatic_fingers' does not match the URDF's joints, which make it 'revolute_jaws'"
    ):
        load_workspace(folder)


def finger_pair_urdf(tmp_path, inward: bool, fingers: int = 2):
    """A hand with sliding fingers 4 cm either side of its centre, each a 20 g body, moving 3 cm
    toward the centre (`inward`) or away from it as their joints go from 0 to 0.03."""
    inertial = '<inertial><origin xyz="0 0 0.02"/><mass value="0.02"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>'
    joints = []
    for index, side in enumerate((1, -1)[:fingers]):
        axis = -side if inward else side
        joints.append(
            f'<link name="finger{index}">{inertial}</link>'
            f'<joint name="finger{index}_joint" type="prismatic"><parent link="hand"/><child link="finger{index}"/>'
            f'<origin xyz="0 {0.04 * side} 0"/><axis xyz="0 {axis} 0"/><limit lower="0" upper="0.03" effort="10" velocity="0.1"/></joint>'
        )
    path = tmp_path / f"hand_{inward}_{fingers}.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="hand"><link name="hand">{inertial}</link>{"".join(joints)}</robot>')
    return path


@pytest.mark.parametrize(("inward", "fingers", "closed"), [(True, 2, 0.03), (False, 2, 0.0), (True, 1, 0.0)])
def test_closed_is_where_the_fingers_meet_else_the_limit_nearer_zero(tmp_path, inward, fingers, closed):
    path = finger_pair_urdf(tmp_path, inward, fingers)
    urdf = read_urdf(path)
    names = [f"finger{index}_joint" for index in range(fingers)]
    got_closed, got_open = closed_and_open(path, [urdf.joints[name] for name in names])
    # Fingers that close as their joints grow (a four-bar gripper is 0 when open) are closed at the upper limit.
    assert got_closed == [closed] * fingers and got_open == [0.03 - closed] * fingers


def test_a_four_bar_grippers_jaws_are_its_fingertips_not_its_linkage(tmp_path):
    # Each side as the TIAGo Pro's: a driven link and a parallel link on the hand, the fingertip on the driven one.
    inertial = '<inertial><mass value="0.02"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>'
    limit = '<limit lower="0" upper="0.8" effort="1" velocity="1"/>'
    parts = []
    for side in (0, 1):
        for link, parent in ((f"driven{side}", "hand"), (f"parallel{side}", "hand"), (f"tip{side}", f"driven{side}")):
            parts.append(
                f'<link name="{link}">{inertial}</link><joint name="{link}_joint" type="revolute"><parent link="{parent}"/>'
                f'<child link="{link}"/><origin xyz="0 0 0.05"/><axis xyz="1 0 0"/>{limit}</joint>'
            )
    path = tmp_path / "four_bar.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="g"><link name="hand">{inertial}</link>{"".join(parts)}</robot>')
    model = pin.buildModelFromUrdf(str(path))
    names = [f"{link}{side}_joint" for side in (0, 1) for link in ("driven", "parallel", "tip")]
    assert [model.names[joint] for joint in jaw_joints(model, names)] == ["tip0_joint", "tip1_joint"]
    # A plain two-finger gripper: both fingers.
    plain = finger_pair_urdf(tmp_path, inward=True)
    assert len(jaw_joints(pin.buildModelFromUrdf(str(plain)), ["finger0_joint", "finger1_joint"])) == 2


def so101_kinematics() -> RobotKinematics:
    urdf = resolve_urdf(SO101_URDF, ".")
    joints = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"]
    spec = RobotSpec.model_validate(
        {
            "name": "so101",
            "urdf": str(urdf),
            "interface": "abs_joint",
            "arms": [
                {
                    "base_frame": "base_link",
                    "tcp_frame": "gripper_frame_link",
                    "joints": joints,
                    "lower": [-1.9, -1.7, -1.6, -1.6, -2.7],
                    "upper": [1.9, 1.7, 1.6, 1.6, 2.8],
                    "max_speed": [3.0] * 5,
                    "home": [0.0] * 5,
                    "gripper": {"joints": ["gripper"], "open": [1.74533], "closed": [-0.174533]},
                }
            ],
            "cameras": [
                {
                    "name": "primary",
                    "position": [1, 0, 1],
                    "look_at": [0, 0, 0],
                    "width": 32,
                    "height": 32,
                    "intrinsics": {"fx": 30, "fy": 30, "cx": 16, "cy": 16},
                }
            ],
        }
    )
    return RobotKinematics(spec, urdf)


def test_five_joint_ik_meets_the_position_exactly_when_the_rotation_cannot_be_met():
    arm = so101_kinematics().arms[0]
    q = np.array([0.3, 0.5, -0.8, 0.6, 0.2])
    position, rotation = arm.fk(q)
    exact = arm.ik(position, rotation, q + 0.1)
    assert exact.converged and exact.position_error < 1e-6 and exact.rotation_error < 1e-6
    tilted = arm.ik(position, pin.exp3(np.array([0.3, 0.2, 0.0])) @ rotation, q)
    # Before the position-first IK, the 6-D least squares traded 3e-4 m of position for rotation.
    assert tilted.position_error < 1e-6
    assert np.linalg.norm(arm.fk(tilted.q)[0] - position) < 1e-6


def test_a_tcp_frame_that_follows_the_convention_is_kept():
    """The AIRBOT's `tcp` already has z = approach, x = finger opening and the clearance: no frame is added."""
    spec = load_template("airbot")[0]
    arm = spec.arms[0]
    rotation = convention_rotation(
        resolve_urdf(spec.urdf, template_dir("airbot")), arm.tcp_frame, arm.joints, arm.gripper.joints, arm.gripper.open, arm.gripper.closed
    )
    assert not needs_new_frame(rotation)
    assert np.allclose(rotation, np.eye(3), atol=1e-3)
    # and it sits 1 cm short of the fingertips, as the measure that places new arms' TCPs finds
    assert fingertip_depth(resolve_urdf(spec.urdf, template_dir("airbot")), spec) == pytest.approx(FINGERTIP_CLEARANCE, abs=5e-4)


TALOS_LEFT_ARM_URDF = "example-robot-data://talos_data/robots/talos_left_arm.urdf"


def test_an_arm_that_works_to_its_side_is_turned_to_face_the_table():
    """The Talos left arm points its TCP down on its base's +y side (the humanoid's left): the base
    turns to try are the URDF's own and about a quarter turn that brings that side to the table (+x)."""
    urdf = resolve_urdf(TALOS_LEFT_ARM_URDF, ".")
    joints = [f"arm_left_{i}_joint" for i in range(2, 8)]
    model = pin.buildModelFromUrdf(str(urdf))
    limits = [
        (
            model.lowerPositionLimit[model.joints[model.getJointId(j)].idx_q],
            model.upperPositionLimit[model.joints[model.getJointId(j)].idx_q],
        )
        for j in joints
    ]
    spec = RobotSpec.model_validate(
        {
            "name": "talos_left_arm",
            "urdf": str(urdf),
            "interface": "abs_joint",
            "arms": [
                {
                    "base_frame": "arm_left_1_link",
                    "tcp_frame": "gripper_left_fingertip_3_link",
                    "joints": joints,
                    "lower": [lo for lo, _ in limits],
                    "upper": [hi for _, hi in limits],
                    "max_speed": [1.0] * 6,
                    "home": [0.0] * 6,
                }
            ],
            "cameras": [
                {
                    "name": "primary",
                    "position": [1, 0, 1],
                    "look_at": [0, 0, 0],
                    "width": 32,
                    "height": 32,
                    "intrinsics": {"fx": 30, "fy": 30, "cx": 16, "cy": 16},
                }
            ],
        }
    )
    kinematics = RobotKinematics(spec, urdf)
    assert down_pointing_side(spec, kinematics) == pytest.approx(math.pi / 2, abs=math.radians(20))
    given, turned = _base_turns(spec, kinematics, 0)
    assert given == 0.0 and turned == pytest.approx(-math.pi / 2, abs=math.radians(20))


# A link with mass, `LINK.format(name)`, for the hand-written URDFs below.
LINK = '<link name="{}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'


def test_continuous_joints_are_bounded_and_unaligned_hinges_are_revolute(tmp_path):
    """Pinocchio stores a continuous joint as (cos, sin); the toolkit needs limits, so new-robot
    bounds the named ones to a turn either way in its URDF copy. A hinge about 0 0 -1 (Pinocchio's
    JointModelRevoluteUnaligned, like the Bravo 7's first finger) is an ordinary revolute joint."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        textwrap.dedent(f"""\
        <robot name="arm">
          {LINK.format("base")}{LINK.format("a")}{LINK.format("b")}
          <joint name="roll" type="continuous"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
            <limit effort="5" velocity="2"/></joint>
          <joint name="jaw" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.1"/><axis xyz="0 0 -1"/>
            <limit lower="0" upper="1" effort="5" velocity="2"/></joint>
          {LINK.format("c")}<joint name="spin" type="continuous"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/></joint>
        </robot>""")
    )
    before = read_urdf(urdf).joints
    assert before["roll"].kind == "continuous" and before["jaw"].kind == "revolute"
    assert bound_continuous_joints(urdf, ["roll", "jaw", "spin"]) == ["roll", "spin"]
    after = read_urdf(urdf).joints["roll"]
    assert after.kind == "revolute" and (after.lower, after.upper) == (pytest.approx(-2 * math.pi), pytest.approx(2 * math.pi))
    assert after.velocity == pytest.approx(2.0)  # the URDF's own limits kept

    # No <limit> at all: bounding makes up no effort (SimRobot refuses a joint with effort 0 by name) ...
    def limit_of(name):
        return next(j for j in ET.parse(urdf).getroot().iter("joint") if j.get("name") == name).find("limit")

    assert (limit_of("spin").get("effort"), limit_of("spin").get("velocity")) == ("0", "0")
    # ... new-robot then gives it the strongest named joint's effort (its robot.yaml note: test_urdf_import).
    tree = ET.parse(urdf)
    next(j for j in tree.getroot().iter("joint") if j.get("name") == "roll").find("limit").set("effort", "7")
    tree.write(urdf)
    assert borrow_missing_efforts(urdf, ["roll", "jaw", "spin"]) == (["spin"], 7.0)
    assert limit_of("spin").get("effort") == "7"
    assert borrow_missing_efforts(urdf, ["roll", "jaw", "spin"]) == ([], None)  # nothing missing any more


def test_an_arm_with_no_effort_anywhere_borrows_none(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        f"""<robot name="arm">{LINK.format("base")}{LINK.format("a")}
        <joint name="spin" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
          <limit lower="-1" upper="1" effort="0" velocity="1"/></joint></robot>"""
    )
    assert borrow_missing_efforts(urdf, ["spin"]) == ([], None)
    assert ET.parse(urdf).getroot().find("joint/limit").get("effort") == "0"
