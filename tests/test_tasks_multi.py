"""The multi-robot pretraining tasks, the bimanual AIRBOT tasks, and the arm templates they use.

Experts run headless with no camera rendered (the outcome does not depend on rendering); the
default suite runs two seeds per task on one arm each, `-m slow` the 50-seed sweeps."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script, template_kinematics

from uniact_adapt.errors import UniactError
from uniact_adapt.scaffold import new_robot
from uniact_adapt.sim.env import SimEnv, robot_geometry
from uniact_adapt.sim.scene import p
from uniact_adapt.sim.tasks import cup_on_plate, get_task
from uniact_adapt.sim.tasks.tabletop import COLOURS
from uniact_adapt.sim.tasks.top_down import GRASP_HEIGHT, TRANSFER_HEIGHT, Grip, TopDownArm
from uniact_adapt.sim.waypoints import ExpertCommand, follow_waypoints
from uniact_adapt.templates import load_template, template_names
from uniact_adapt.workspace import load_workspace

REPO = Path(__file__).resolve().parents[1]
# The one-arm templates, each with the object region its task.yaml keeps.
REGION_ARMS = sorted(name for name in template_names() if load_template(name)[1].object_region is not None)
PRETRAINING_TASKS = ["lift", "pick_place", "push", "stack_colors"]
BIMANUAL_TASKS = ["transport_pen", "cup_on_plate"]
GENERATED_ARMS = ["kuka_iiwa", "xarm6", "ur5", "z1"]
# One cheap arm per task for the default suite; the 7-DoF arms' IK is the slowest.
QUICK = {
    "lift": "xarm6",
    "pick_place": "z1",
    "push": "ur5",
    "stack_colors": "panda",
    "transport_pen": "airbot_bimanual",
    "cup_on_plate": "airbot_bimanual",
}
# The field of each episode that the instruction names (the object or place it decides).
TARGET_FIELDS = {"lift": ["target"], "pick_place": ["cube", "tray"], "push": ["cube", "square"], "stack_colors": ["top", "bottom"]}


@pytest.fixture(scope="module")
def workspaces(tmp_path_factory):
    root = tmp_path_factory.mktemp("multi")
    cache = {}

    def get(robot: str):
        if robot not in cache:
            cache[robot] = load_workspace(new_robot(robot, out=root / robot))
        return cache[robot]

    return get


def make_env(workspaces, task: str, robot: str, variant: str = "easy") -> SimEnv:
    return workspaces(robot).sim_env(task=task, variant=variant, cameras=[])


def drive(env: SimEnv, commands, within_speed_caps: bool = True) -> tuple[bool, int]:
    """Execute expert commands through the env's interface; (success after the last, steps)."""
    success, steps = False, 0
    for command in commands:
        action = env.interface.relabel(env.kinematics, command.q[None], command.gripper[None], env.q_commanded)[0]
        result = env.step(action)
        assert not (within_speed_caps and result.command.clamped), "the expert must respect the joint speed caps"
        success, steps = result.success, steps + 1
    return success, steps


def run_expert(env: SimEnv, seed: int, within_speed_caps: bool = True) -> bool:
    env.reset(seed)
    success, steps = drive(env, env.expert(), within_speed_caps)
    assert steps > 0
    return success


# Templates -------------------------------------------------------------------------------


@pytest.mark.parametrize("arm", GENERATED_ARMS)
def test_generated_arm_urdfs_are_reproduced_by_their_script(arm, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "tools"))  # the script imports the AIRBOT generator's pieces
    monkeypatch.delitem(sys.modules, "make_airbot_urdf", raising=False)
    module = load_script(REPO / "tools" / "make_arm_with_gripper.py", monkeypatch)
    (written,) = module.generate(tmp_path, [arm])
    assert written.read_text() == (REPO / "robot_templates" / arm / f"{arm}.urdf").read_text()


@pytest.mark.parametrize("arm", REGION_ARMS)
def test_every_arm_template_validates_and_points_its_tcp_down_at_home(arm, tmp_path):
    """new-robot checks the spec against the URDF in Pinocchio and PyBullet; at home the TCP's
    approach axis (z) points down, so every top-down motion starts without a wrist flip."""
    assert arm in template_names()
    load_workspace(new_robot(arm, out=tmp_path / arm))
    kinematics = template_kinematics(arm).arms[0]
    _, rotation = kinematics.fk(kinematics.home)
    assert rotation[:, 2] @ np.array([0.0, 0.0, -1.0]) > 0.999


@pytest.mark.parametrize("arm", REGION_ARMS)
def test_each_arm_reaches_the_corners_of_its_region_top_down(arm, workspaces):
    """From home, the expert's straight TCP paths reach every corner of the arm's object region
    at the transfer and the grasp height, with the fingers turned 45 degrees either way."""
    workspace = workspaces(arm)
    env = workspace.sim_env(task="lift", cameras=[])
    try:
        env.reset(0)
        start = ExpertCommand(q=env.q_commanded, gripper=np.ones(1))
        hand = TopDownArm(env.robot, env.kinematics, start)
        region, kinematics = workspace.task.object_region, env.kinematics.arms[0]
        for x in region.x:
            for y in region.y:
                for turn in (-math.pi / 4, math.pi / 4):
                    goals = [
                        hand.waypoint((x, y, height), hand.yaw + turn, 1.0) for height in (TRANSFER_HEIGHT, GRASP_HEIGHT, TRANSFER_HEIGHT)
                    ]
                    commands = list(follow_waypoints(env.kinematics, start, goals[:2], 20.0))
                    position, rotation = kinematics.fk(commands[-1].q)
                    assert np.linalg.norm(position - goals[1].goals[0].position) < 1e-3, (x, y, turn)
                    assert np.linalg.norm(rotation - goals[1].goals[0].rotation) < 1e-2, (x, y, turn)
    finally:
        env.close()


# Experts ---------------------------------------------------------------------------------


@pytest.mark.parametrize("task", PRETRAINING_TASKS + BIMANUAL_TASKS)
def test_expert_succeeds(task, workspaces):
    env = make_env(workspaces, task, QUICK[task])
    try:
        assert all(run_expert(env, seed) for seed in (0, 1))
    finally:
        env.close()


@pytest.mark.parametrize(("variant", "successes_allowed"), [("easy", {0, 1}), ("thick", {3})])
def test_only_the_thick_plate_survives_a_grasp_8mm_too_high(variant, successes_allowed, workspaces, monkeypatch):
    """The margin the `thick` variant exists for: a learned policy's plate grasps land a few mm
    high, and on the 1.4 cm rim of `easy` the fingertips then slip off (README, bimanual results).
    Counted over three layouts: a single marginal contact can go either way on another CPU (seed 0's
    easy grasp held on one machine and slipped on another; seeds 1 and 2 slipped, thick held all)."""
    shape = cup_on_plate.PLATES[variant]
    monkeypatch.setitem(cup_on_plate.PLATES, variant, dataclasses.replace(shape, grasp_height=shape.grasp_height + 0.008))
    env = make_env(workspaces, "cup_on_plate", "airbot_bimanual", variant)
    try:
        successes = 0
        for seed in (0, 1, 2):
            successes += run_expert(env, seed, within_speed_caps=False)  # an expert whose grasp failed moves oddly
            plate_z = env.episode.scene.pose(env.episode.plate)[0][2]
            assert plate_z == pytest.approx(shape.primitive.height / 2, abs=0.005)  # on the table either way
        assert successes in successes_allowed
    finally:
        env.close()


@pytest.mark.parametrize("task", PRETRAINING_TASKS)
def test_hard_variant_adds_a_cube_and_its_expert_succeeds(task, workspaces):
    easy, hard = make_env(workspaces, task, "z1"), make_env(workspaces, task, "z1", "hard")
    try:
        easy.reset(3)
        assert run_expert(hard, 3)
        assert len(hard.episode.cubes) == len(easy.episode.cubes) + 1
    finally:
        easy.close()
        hard.close()


# Language --------------------------------------------------------------------------------


def body_colour(env: SimEnv, body: int) -> tuple[float, ...]:
    return tuple(round(c, 3) for c in p.getVisualShapeData(body, physicsClientId=env.scene.client)[0][7])


@pytest.mark.parametrize("task", PRETRAINING_TASKS)
def test_the_instruction_names_what_the_scene_shows_and_changes_with_the_seed(task, workspaces):
    env = make_env(workspaces, task, "xarm6")
    try:
        instructions = set()
        for seed in range(4):
            env.reset(seed)
            episode = env.episode
            names = [getattr(episode, field) for field in TARGET_FIELDS[task]]
            for name in names:
                assert f"the {name} " in env.instruction
            # The named cube really has that colour, and no other cube does.
            cube = episode.cubes[names[0]]
            assert body_colour(env, cube) == tuple(round(c, 3) for c in COLOURS[names[0]])
            assert sum(body_colour(env, b) == body_colour(env, cube) for b in episode.cubes.values()) == 1
            if task == "lift":  # the language benchmark reads the named cube as the first object
                np.testing.assert_allclose(episode.object_centres()[0], env.scene.pose(cube)[0])
            instructions.add(env.instruction)
        assert len(instructions) > 1
    finally:
        env.close()


def other_colour(task: str, episode, field: str) -> str:
    """An object of the same kind as the one `field` names, not named by the instruction."""
    pool = getattr(episode, {"target": "cubes", "cube": "cubes", "tray": "trays", "square": "squares"}[field])
    named = {getattr(episode, f) for f in TARGET_FIELDS[task]}
    return next(colour for colour in pool if colour not in named)


@pytest.mark.parametrize(
    ("task", "field"), [("lift", "target"), ("pick_place", "cube"), ("pick_place", "tray"), ("push", "cube"), ("stack_colors", "top")]
)
def test_doing_it_with_the_wrong_object_does_not_succeed(task, field, workspaces):
    """The expert of the same episode retargeted to another object (the other cube, the other
    tray, or the cubes swapped) achieves its own goal, and the instructed goal stays unmet."""
    env = make_env(workspaces, task, "xarm6")
    try:
        env.reset(5)
        episode = env.episode
        if field == "top":  # put the bottom cube on the top one instead
            wrong = dataclasses.replace(episode, top=episode.bottom, bottom=episode.top)
        else:
            wrong = dataclasses.replace(episode, **{field: other_colour(task, episode, field)})
        assert wrong.instruction != episode.instruction
        success, _ = drive(env, wrong.expert(env.kinematics, ExpertCommand(q=env.q_commanded, gripper=np.ones(1))))
        assert wrong.success()
        assert not success and not episode.success()
    finally:
        env.close()


# Helpers and bad input -------------------------------------------------------------------


def test_a_grip_puts_the_tcp_where_the_held_object_lands_at_the_goal():
    grip = Grip(offset=np.array([0.01, -0.02]), height=-0.03, yaw=0.4)
    tcp_xy, tcp_yaw = grip.tcp_for((0.3, 0.1), 1.0)
    c, s = math.cos(tcp_yaw), math.sin(tcp_yaw)
    assert np.allclose(tcp_xy + np.array([[c, -s], [s, c]]) @ grip.offset, (0.3, 0.1))
    assert tcp_yaw + grip.yaw == pytest.approx(1.0)


def template_geometry(robot: str, keep_region: bool = True):
    spec, task_config = load_template(robot)
    if not keep_region:
        task_config = task_config.model_copy(update={"object_region": None})
    return robot_geometry(spec, template_kinematics(robot), task_config)


def test_tasks_refuse_robots_that_cannot_do_them_and_unknown_names():
    bimanual, panda = template_geometry("airbot_bimanual"), template_geometry("panda")
    for task in PRETRAINING_TASKS:
        with pytest.raises(
            UniactError, match=rf"task '{task}' cannot run on robot 'airbot_bimanual': it needs 1 arm\(s\), the robot has 2"
        ):
            get_task(task, bimanual)
        with pytest.raises(UniactError, match=f"task '{task}' has no variant 'medium'"):
            get_task(task, panda, "medium")
    for task in BIMANUAL_TASKS:
        with pytest.raises(UniactError, match=rf"task '{task}' cannot run on robot 'panda': it needs 2 arm\(s\), the robot has 1"):
            get_task(task, panda)
    with pytest.raises(UniactError, match="unknown task 'lfit'"):
        get_task("lfit")


def test_a_renamed_arm_without_a_region_gets_one_from_its_geometry():
    """No task knows robots by name: the Z1 under another name and without task.yaml's region
    still runs lift, in the region its reach gives (at most the AIRBOT main job's size), most of
    which lies in the hand-tuned one."""
    spec, task_config = load_template("z1")
    renamed = spec.model_copy(update={"name": "my_arm"})
    geometry = robot_geometry(renamed, template_kinematics("z1"), task_config.model_copy(update={"object_region": None}))
    region = get_task("lift", geometry).region
    tuned = task_config.object_region
    overlap_x = min(region.x[1], tuned.x[1]) - max(region.x[0], tuned.x[0])
    overlap_y = min(region.y[1], tuned.y[1]) - max(region.y[0], tuned.y[0])
    area = (region.x[1] - region.x[0]) * (region.y[1] - region.y[0])
    assert overlap_x * overlap_y > 0.8 * area and overlap_x > 0.1 and overlap_y > 0.2, region


# Sweeps (-m slow) ------------------------------------------------------------------------


def sweep_rows() -> list[tuple[str, str, str]]:
    rows = []
    for name in PRETRAINING_TASKS + BIMANUAL_TASKS:
        task = get_task(name)
        for robot in template_names():
            if task.refusal(template_geometry(robot)) is None:
                rows += [(name, variant, robot) for variant in task.variants]
    return rows


@pytest.mark.slow
@pytest.mark.parametrize(("task", "variant", "robot"), sweep_rows())
def test_expert_succeeds_on_95_percent_of_50_seeds(task, variant, robot, workspaces):
    """(The joint speed envelope may clamp a rare tick of a 7-DoF arm, whose IK drifts toward home
    in the null space while the TCP holds still: the benchmark counts those ticks.)"""
    env = make_env(workspaces, task, robot, variant)
    try:
        successes = sum(run_expert(env, seed, within_speed_caps=env.kinematics.arms[0].arm.dof <= 6) for seed in range(50))
    finally:
        env.close()
    assert successes >= 48, f"{task}/{variant} on {robot}: {successes}/50"
