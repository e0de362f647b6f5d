"""Simulation: cameras, the simulated robot, scenes, the stack_cube task and its expert, videos."""

from __future__ import annotations

import math
import subprocess
import sys

import av
import numpy as np
import pytest
from PIL import Image

from uniact_adapt.errors import UniactError
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import CameraSpec, Intrinsics
from uniact_adapt.scaffold import new_robot
from uniact_adapt.sim.env import SimEnv
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Camera, Primitive, Scene, SceneConfig, p, place_apart, projection_matrix
from uniact_adapt.sim.tasks import get_task, register_task, task_names
from uniact_adapt.sim.tasks.stack_cube import CLUTTER_MARGIN, CUBE, CUBOID, FINGER_REACH, StackCube
from uniact_adapt.sim.video import VideoWriter, tile
from uniact_adapt.workspace import load_workspace


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    return load_workspace(new_robot("airbot", out=tmp_path_factory.mktemp("sim") / "airbot"))


@pytest.fixture(scope="module")
def env(workspace):
    """An AIRBOT stack_cube environment that renders no camera (fast)."""
    env = workspace.sim_env(cameras=[])
    yield env
    env.close()


def run_expert(env: SimEnv, seed: int) -> tuple[bool, int]:
    env.reset(seed)
    success, steps = False, 0
    for action in env.expert_actions():
        result = env.step(action)
        assert not result.command.clamped, "the expert must respect the joint speed caps"
        success, steps = result.success, steps + 1
    return success, steps


# Cameras -----------------------------------------------------------------------------------


def project(camera: Camera, point: np.ndarray) -> tuple[float, float]:
    """Pixel (u, v) of a world point seen by a world-frame camera."""
    x, y = camera.image_positions(np.asarray(point, dtype=float)[None], np.zeros(3), np.eye(3))[0]
    return (x + 1) / 2 * camera.spec.width, (y + 1) / 2 * camera.spec.height


def test_projection_follows_the_pinhole_intrinsics():
    """An off-centre principal point and unequal focal lengths land where u = cx + fx X/Z says."""
    spec = CameraSpec(
        name="c",
        position=[0.0, 0.0, 1.0],
        look_at=[0.0, 0.0, 0.0],
        up=[0.0, 1.0, 0.0],
        width=80,
        height=60,
        intrinsics=Intrinsics(fx=70.0, fy=50.0, cx=30.0, cy=20.0),
    )
    camera = Camera(spec)
    # Looking down -z with up = +y: image right is +x, image down is -y; depth 1 m.
    assert project(camera, np.array([0.0, 0.0, 0.0])) == pytest.approx((30.0, 20.0), abs=1e-6)
    assert project(camera, np.array([0.1, 0.0, 0.0])) == pytest.approx((37.0, 20.0), abs=1e-6)
    assert project(camera, np.array([0.0, -0.2, 0.0])) == pytest.approx((30.0, 30.0), abs=1e-6)
    assert len(projection_matrix(spec)) == 16


def test_observations_say_where_the_tcp_and_the_task_objects_are_in_the_image(workspace):
    from uniact_adapt.sim.env import MAX_OBJECTS

    env = workspace.sim_env(cameras=["primary"])
    try:
        observation = env.reset(3)
        image, slots = observation.images["primary"], observation.pixels["primary"]
        assert slots.shape == (1 + MAX_OBJECTS, 3)
        assert slots[:, 2].tolist() == [1, 1, 1] + [0] * (MAX_OBJECTS - 2)  # the TCP, the cube, the cuboid
        assert not slots[3:].any()
        height, width = image.shape[:2]
        for (x, y, _), primitive in zip(slots[1:3], (CUBE, CUBOID)):
            colour = image[int((y + 1) / 2 * height), int((x + 1) / 2 * width)].astype(float)
            assert np.argmax(colour) == np.argmax(primitive.rgba[:3]) and colour.max() > 2 * colour.min()
        tcp_before = slots[0, :2]
        actions = env.expert_actions()
        for _ in range(15):
            observation = env.step(next(actions)).observation
        assert np.linalg.norm(observation.pixels["primary"][0, :2] - tcp_before) > 0.05  # the arm moved in the image
        np.testing.assert_allclose(observation.pixels["primary"][1:3], slots[1:3], atol=1e-3)  # the objects did not
    finally:
        env.close()


def test_wrist_camera_sees_from_its_link_and_world_camera_stays(workspace):
    env = workspace.sim_env()
    try:
        first = env.reset(0)
        q = env.home.copy()
        q[0] += 0.6  # turn the base: the wrist camera sweeps over the table
        env.robot.reset(q, np.ones(1))
        env.scene.step()
        moved = env.observe()
        assert set(first.images) == {"primary", "wrist"}
        assert first.images["wrist"].shape == (128, 128, 3) and first.images["wrist"].dtype == np.uint8
        assert np.abs(first.images["wrist"].astype(int) - moved.images["wrist"]).mean() > 3
        # What a world camera placed at the TCP's current pose sees, pixel for pixel.
        spec = workspace.robot.camera("wrist")
        position, rotation = env.robot.frame_pose(spec.frame)
        world = spec.model_copy(
            update={
                "frame": "world",
                "position": list(position + rotation @ spec.position),
                "look_at": list(position + rotation @ spec.look_at),
                "up": list(rotation @ spec.up),
            }
        )
        assert np.array_equal(env.scene.render(Camera(world), np.zeros(3), np.eye(3)), moved.images["wrist"])
        # The world camera sees the arm move, but its view itself is unchanged: most pixels stay
        # (the arm fills about a fifth of AIRBOT's primary view).
        same = (np.abs(first.images["primary"].astype(int) - moved.images["primary"]).sum(axis=2) == 0).mean()
        assert same > 0.6
    finally:
        env.close()


# The simulated robot ----------------------------------------------------------------------


def test_robot_tracks_commands_within_effort_limits_and_reports_the_tcp(env):
    env.reset(0)
    robot, arm = env.robot, env.kinematics.arms[0]
    target = env.home + np.array([0.1, -0.05, 0.08, 0.1, -0.1, 0.2])
    for _ in range(20):
        robot.command(target, np.array([0.5]))
        env.scene.step()
    assert np.abs(robot.joint_positions() - target).max() < 2e-3
    # The one gripper mapping: opening 0.5 puts each finger half way (0.018 of 0.036 m).
    fingers = [p.getJointState(robot.body, j, physicsClientId=env.scene.client)[0] for j in robot.finger_joints[0]]
    assert fingers == pytest.approx([0.018, 0.018], abs=1e-3)
    assert robot.gripper_openings() == pytest.approx([0.5], abs=0.03)
    torques = [abs(p.getJointState(robot.body, j, physicsClientId=env.scene.client)[3]) for j in robot.arm_joints]
    assert all(t <= e + 1e-6 for t, e in zip(torques, [18, 18, 18, 3, 3, 3]))
    position, rotation = arm.fk(robot.joint_positions())
    pose = robot.tcp_poses()
    assert pose[:3] == pytest.approx(position, abs=1e-5)
    measured = np.array(p.getMatrixFromQuaternion(pose[3:].tolist())).reshape(3, 3)
    assert np.abs(measured - rotation).max() < 1e-5 and pose[6] >= 0


def test_joints_no_arm_commands_hold_their_rest_posture_as_the_kinematic_model_does(workspace):
    # The AIRBOT as if only its base joint were an arm joint and the rest were the uncommanded
    # part of a whole-robot URDF, pushed off their posture (as a hand resting on the table pushes a
    # torso): PyBullet's default motors would keep them where the push left them.
    arm = workspace.robot.arms[0]
    base_only = arm.model_copy(
        update={
            "joints": arm.joints[:1],
            "lower": arm.lower[:1],
            "upper": arm.upper[:1],
            "home": arm.home[:1],
            "max_speed": arm.max_speed[:1],
            "gripper": None,
        }
    )
    wrist, bent = arm.joints[4], 0.8  # the upright arm's wrist bent, clear of the table
    spec = workspace.robot.model_copy(update={"arms": [base_only], "rest_posture": {wrist: bent}})
    scene = Scene(SceneConfig(), 20.0)
    try:
        scene.reset(np.random.default_rng(0))
        robot = SimRobot(scene, spec, workspace.urdf_path)
        robot.reset(np.array([0.3]), np.array([1.0]))
        client = scene.client
        names = {
            p.getJointInfo(robot.body, j, physicsClientId=client)[1].decode(): j
            for j in range(p.getNumJoints(robot.body, physicsClientId=client))
        }
        others = {
            name: j
            for name, j in names.items()
            if j not in robot.arm_joints and p.getJointInfo(robot.body, j, physicsClientId=client)[2] != p.JOINT_FIXED
        }
        assert set(others) == set(arm.joints[1:] + arm.gripper.joints)
        for joint in others.values():
            p.resetJointState(
                robot.body, joint, p.getJointState(robot.body, joint, physicsClientId=client)[0] + 0.01, physicsClientId=client
            )
        for _ in range(20):
            scene.step()
        held = {name: p.getJointState(robot.body, j, physicsClientId=client)[0] for name, j in others.items()}
        assert held == pytest.approx({name: bent if name == wrist else 0.0 for name in others}, abs=2e-3)
        assert robot.joint_positions() == pytest.approx([0.3], abs=2e-3)
        # The simulated TCP is where the kinematic model, with the same rest posture, puts it.
        position, _ = RobotKinematics(spec, model=workspace.kinematics().model).arms[0].fk(robot.joint_positions())
        assert robot.frame_pose(arm.tcp_frame)[0] == pytest.approx(position, abs=2e-3)
    finally:
        scene.close()


def test_a_joint_the_urdf_lacks_is_refused(workspace):
    spec = workspace.robot.model_copy(update={"arms": [workspace.robot.arms[0].model_copy(update={"tcp_frame": "no_such_link"})]})
    scene = Scene(SceneConfig(), 20.0)
    try:
        scene.reset(np.random.default_rng(0))
        with pytest.raises(UniactError, match="no_such_link"):
            SimRobot(scene, spec, workspace.urdf_path)
    finally:
        scene.close()


def test_physics_substeps_divide_the_control_tick():
    scene = Scene(SceneConfig(physics_hz=240), 20.0)
    assert scene.substeps == 12 and scene.timestep == pytest.approx(1 / 240)
    scene.close()
    scene = Scene(SceneConfig(physics_hz=240), 50.0)  # 4.8 substeps: round up, shorten the step
    assert scene.substeps == 5 and scene.timestep * scene.substeps == pytest.approx(1 / 50)
    scene.close()


# Scenes and layouts -----------------------------------------------------------------------


def test_place_apart_keeps_gaps_and_refuses_impossible_layouts():
    rng = np.random.default_rng(1)
    for _ in range(50):
        radii = list(rng.uniform(0.01, 0.03, size=5))
        occupied = [(np.array([0.3, 0.0]), 0.05)]
        centres = place_apart(rng, radii, (0.1, 0.5), (-0.2, 0.2), gap=0.01, occupied=occupied)
        circles = occupied + list(zip(centres, radii))
        for i, (a, ra) in enumerate(circles):
            for b, rb in circles[i + 1 :]:
                assert np.linalg.norm(a - b) >= ra + rb + 0.01 - 1e-12
    with pytest.raises(RuntimeError, match="too crowded"):
        place_apart(rng, [0.05] * 10, (0.0, 0.1), (0.0, 0.1), gap=0.0, tries=50)


def object_poses(env: SimEnv) -> list[np.ndarray]:
    bodies = range(p.getNumBodies(physicsClientId=env.scene.client))
    return [np.array(p.getBasePositionAndOrientation(b, physicsClientId=env.scene.client)[0]) for b in bodies]


def test_an_episode_is_a_function_of_its_seed(workspace):
    env = workspace.sim_env(variant="hard", cameras=["primary"])
    try:
        a = env.reset(5)
        poses_a = object_poses(env)
        b = env.reset(5)
        assert np.array_equal(a.images["primary"], b.images["primary"])
        assert all(np.array_equal(x, y) for x, y in zip(poses_a, object_poses(env)))
        env.reset(6)
        assert not all(np.allclose(x, y) for x, y in zip(poses_a, object_poses(env)))
    finally:
        env.close()


def test_randomization_changes_the_look_not_the_layout(workspace):
    plain = workspace.sim_env(cameras=["primary"])
    randomized = workspace.sim_env(cameras=["primary"], scene_config=SceneConfig.randomized())
    try:
        image_plain = plain.reset(3).images["primary"]
        image_random = randomized.reset(3).images["primary"]
        assert all(np.allclose(x, y) for x, y in zip(object_poses(plain), object_poses(randomized)))
        assert np.abs(image_plain.astype(int) - image_random).mean() > 5
        colours = set()
        for seed in range(3):
            randomized.reset(seed)
            colours.add(randomized.scene.table_rgba)
        assert len(colours) == 3
    finally:
        plain.close()
        randomized.close()


# The stack_cube task ----------------------------------------------------------------------


def test_stack_cube_layouts_stay_in_the_workspace_and_apart(workspace):
    """Objects in the AIRBOT's object region (task.yaml), clutter in it widened by the margins."""
    region = workspace.task.object_region
    near, far, side = CLUTTER_MARGIN
    clutter_x, clutter_y = (region.x[0] - near, region.x[1] + far), (region.y[0] - side, region.y[1] + side)
    assert clutter_x + clutter_y == pytest.approx((0.14, 0.44, -0.2, 0.2))
    for variant, seeds in (("easy", range(10)), ("hard", range(10))):
        env = workspace.sim_env(variant=variant, cameras=[])
        try:
            for seed in seeds:
                env.reset(seed)
                cube, cuboid = env.scene.pose(env.episode.cube)[0], env.scene.pose(env.episode.cuboid)[0]
                for xy in (cube[:2], cuboid[:2]):
                    assert region.x[0] <= xy[0] <= region.x[1] and region.y[0] <= xy[1] <= region.y[1]
                assert np.linalg.norm(cube[:2] - cuboid[:2]) >= FINGER_REACH + CUBOID.footprint_radius
                clutter = [
                    b
                    for b in range(p.getNumBodies(physicsClientId=env.scene.client))
                    if b not in (env.scene.table, env.robot.body, env.episode.cube, env.episode.cuboid)
                ]
                if variant == "easy":
                    assert clutter == []
                    continue
                assert 3 <= len(clutter) <= 6
                for body in clutter:
                    xy = env.scene.pose(body)[0][:2]
                    assert clutter_x[0] <= xy[0] <= clutter_x[1] and clutter_y[0] <= xy[1] <= clutter_y[1]
                    assert np.linalg.norm(xy - cube[:2]) > FINGER_REACH
        finally:
            env.close()


def test_success_needs_the_cube_resting_on_the_cuboid(env):
    env.reset(2)
    scene, episode = env.scene, env.episode
    assert not env.episode.success()
    cuboid_position, cuboid_rotation = scene.pose(episode.cuboid)
    quaternion = p.getBasePositionAndOrientation(episode.cuboid, physicsClientId=scene.client)[1]

    def put_cube(position):
        p.resetBasePositionAndOrientation(episode.cube, position.tolist(), quaternion, physicsClientId=scene.client)
        for _ in range(10):
            scene.step()

    on_top = cuboid_position + np.array([0, 0, (CUBOID.height + CUBE.height) / 2 + 0.001])
    put_cube(on_top)
    assert episode.success()
    put_cube(on_top + cuboid_rotation @ np.array([CUBOID.size[0] / 2 + 0.02, 0, 0]) - [0, 0, CUBOID.height])  # beside it
    assert not episode.success()


def test_expert_succeeds_on_easy_and_hard(workspace, env):
    lengths = []
    for seed in range(2):
        success, steps = run_expert(env, seed)
        assert success, f"easy seed {seed}"
        lengths.append(steps)
    hard = workspace.sim_env(variant="hard", cameras=[])
    try:
        assert run_expert(hard, 0)[0]
    finally:
        hard.close()
    assert all(100 <= n <= 170 for n in lengths)


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["easy", "hard"])
def test_expert_succeeds_on_95_percent_of_50_seeds(workspace, variant):
    env = workspace.sim_env(variant=variant, cameras=[])
    try:
        successes = sum(run_expert(env, seed)[0] for seed in range(50))
    finally:
        env.close()
    assert successes >= 48


# Task lookup ------------------------------------------------------------------------------


def test_task_lookup_names_the_alternatives(workspace, tmp_path):
    assert "stack_cube" in task_names()
    with pytest.raises(UniactError, match=r"unknown task 'stak_cube'; tasks: .*stack_cube"):
        get_task("stak_cube")
    with pytest.raises(UniactError, match="no variant 'medium'; variants: easy, hard"):
        get_task("stack_cube", variant="medium")
    bimanual = load_workspace(new_robot("airbot_bimanual", out=tmp_path / "bimanual"))
    with pytest.raises(UniactError, match=r"task 'stack_cube' cannot run on robot 'airbot_bimanual': it needs 1 arm\(s\), the robot has 2"):
        bimanual.sim_env(task="stack_cube")
    with pytest.raises(ValueError, match="registered twice"):
        register_task(StackCube)


def test_importing_the_package_registers_every_task_module():
    """A new task is a new module: the package finds it without being told."""
    code = "import uniact_adapt.sim.tasks as tasks; print(','.join(tasks.task_names()))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    assert "stack_cube" in result.stdout.strip().split(",")


def test_unknown_camera_is_refused(workspace):
    with pytest.raises(UniactError, match="unknown camera 'top'"):
        workspace.sim_env(cameras=["top"])


def test_actions_go_through_the_interface_and_its_safety_envelope(workspace):
    env = workspace.sim_env(interface="rel_joint", cameras=[])
    try:
        env.reset(0)
        result = env.step(np.zeros(7))  # no motion, gripper closed
        assert np.allclose(result.command.q, env.home) and result.command.gripper[0] == 0.0
        big = np.zeros(7)
        big[0] = 1.0  # 1 rad in one tick: beyond 3.14 rad/s at 20 Hz
        result = env.step(big)
        assert result.command.clamped and result.command.q[0] == pytest.approx(env.home[0] + 3.14 / 20)
    finally:
        env.close()


# Videos -----------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_writer_writes_a_complete_file_or_nothing(tmp_path, suffix):
    frames = [np.full((33, 48, 3), 20 * i, dtype=np.uint8) for i in range(6)]
    path = tmp_path / f"episodes{suffix}"
    with VideoWriter(path, fps=20) as video:
        for frame in frames:
            video.append(frame)
    assert list(tmp_path.iterdir()) == [path]
    if suffix == ".mp4":
        with av.open(str(path)) as container:
            decoded = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
        assert len(decoded) == 6 and decoded[0].shape == (34, 48, 3)  # padded to even sizes
    else:
        assert Image.open(path).n_frames == 6
    with pytest.raises(RuntimeError):
        with VideoWriter(tmp_path / f"broken{suffix}", fps=20) as video:
            video.append(frames[0])
            raise RuntimeError("interrupted")
    assert not (tmp_path / f"broken{suffix}").exists() and len(list(tmp_path.iterdir())) == 1
    with VideoWriter(tmp_path / f"empty{suffix}", fps=20):
        pass
    assert not (tmp_path / f"empty{suffix}").exists()


QUIET_AFTER_LEROBOT = """
import sys
import av
import numpy as np
from uniact_adapt.sim.video import VideoWriter
av.logging.restore_default_callback()  # what LeRobot's dataset encoder leaves behind
with VideoWriter(sys.argv[1], fps=20) as video:
    for value in range(8):
        video.append(np.full((32, 32, 3), 30 * value, dtype=np.uint8))
"""


def test_video_writer_prints_nothing_even_after_lerobots_encoder(tmp_path):
    """make demo's evaluation printed libx264's settings and statistics (some 30 lines per video)
    once collection had run LeRobot's encoder, which restores libav's default logging."""
    done = subprocess.run([sys.executable, "-c", QUIET_AFTER_LEROBOT, str(tmp_path / "v.mp4")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "v.mp4").is_file() and done.stdout == "" and "libx264" not in done.stderr


def test_video_refuses_unknown_formats_and_tiles_cameras(tmp_path):
    with pytest.raises(UniactError, match=r"unknown format '\.avi'"):
        VideoWriter(tmp_path / "x.avi", fps=20)
    assert not list(tmp_path.iterdir())
    tiled = tile([np.zeros((4, 5, 3), np.uint8), np.ones((6, 2, 3), np.uint8)])
    assert tiled.shape == (6, 7, 3) and tiled[5, 0].sum() == 0 and tiled[5, 6].sum() == 3


def test_cube_primitive_geometry():
    assert CUBE.height == pytest.approx(0.03) and CUBE.footprint_radius == pytest.approx(0.03 * math.sqrt(2) / 2)
    assert Primitive("sphere", (0.02,), (1, 1, 1, 1)).height == pytest.approx(0.04)
    assert Primitive("cylinder", (0.02, 0.05), (1, 1, 1, 1)).footprint_radius == pytest.approx(0.02)
