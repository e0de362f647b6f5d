"""Shared fixtures: robot specs from the shipped templates and an AIRBOT expert-like trajectory; loading scripts."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
# One thread per process, subprocesses included, when the suite runs in one process per core
# (`make test`): torch's threads spin while they wait, so two processes of two threads on two
# cores slowed the kill -9 test from 40 s alone to 461 s in the suite (`pytest -n 2` without this).
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ["OMP_NUM_THREADS"] = "1"

from uniact_adapt.robot.kinematics import RobotKinematics  # noqa: E402
from uniact_adapt.robot.urdf import resolve_urdf  # noqa: E402
from uniact_adapt.templates import load_template, template_dir  # noqa: E402

# The CLI under `accelerate launch` in two CPU processes (the data-parallel path, tested on CPU).
TWO_CPU_PROCESSES = [
    sys.executable, "-m", "accelerate.commands.launch", "--cpu", "--num_processes", "2", "--num_machines", "1",
    "--mixed_precision", "no", "--dynamo_backend", "no", "-m", "uniact_adapt_cli.main",
]  # fmt: skip


def load_script(path: Path, monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    """A script of tools/ loaded as a module, registered in sys.modules for the test
    (a dataclass looks its module up there)."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)
    return module


def template_kinematics(name: str) -> RobotKinematics:
    spec = load_template(name)[0]
    return RobotKinematics(spec, resolve_urdf(spec.urdf, template_dir(name)))


@pytest.fixture(scope="session")
def airbot() -> RobotKinematics:
    return template_kinematics("airbot")


@pytest.fixture(scope="session")
def airbot_bimanual() -> RobotKinematics:
    return template_kinematics("airbot_bimanual")


@pytest.fixture(scope="session")
def pick_and_place():
    return pick_and_place_trajectory


def pick_and_place_trajectory(kinematics, arm_index: int = 0, shift=(0.0, 0.0), speed=0.1, rate=20.0):
    """Commanded joints and gripper of a top-down pick-and-place, as a scripted expert makes it:
    straight TCP segments at `speed` m/s with a yaw turn, solved by warm-started IK.

    Returns (q_commanded (T, dof), gripper (T,), q_start (dof,)).
    """
    arm = kinematics.arms[arm_index]
    q = arm.home.copy()
    start_position, down = arm.fk(q)
    dx, dy = shift
    waypoints = [  # (position, yaw change in rad, gripper opening)
        ((0.25 + dx, 0.06 + dy, 0.12), 0.0, 1.0),
        ((0.25 + dx, 0.06 + dy, 0.03), 0.3, 1.0),
        ((0.25 + dx, 0.06 + dy, 0.03), 0.3, 0.0),
        ((0.25 + dx, 0.06 + dy, 0.12), 0.3, 0.0),
        ((0.32 + dx, -0.05 + dy, 0.12), -0.2, 0.0),
        ((0.32 + dx, -0.05 + dy, 0.06), -0.2, 0.0),
        ((0.32 + dx, -0.05 + dy, 0.06), -0.2, 1.0),
        ((0.32 + dx, -0.05 + dy, 0.12), -0.2, 1.0),
    ]
    q_commanded, gripper = [], []
    position, yaw, opening = np.array(start_position), 0.0, 1.0
    for target, target_yaw, target_opening in waypoints:
        target = np.array(target)
        steps = max(int(np.ceil(np.linalg.norm(target - position) / (speed / rate))), 5)
        for k in range(1, steps + 1):
            alpha = k / steps
            p = position + alpha * (target - position)
            c, s = np.cos(yaw + alpha * (target_yaw - yaw)), np.sin(yaw + alpha * (target_yaw - yaw))
            rotation = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ down
            result = arm.ik(p, rotation, q)
            assert result.converged, f"expert waypoint {p} unreachable"
            q = result.q
            q_commanded.append(q)
            gripper.append(opening + alpha * (target_opening - opening))
        position, yaw, opening = target, target_yaw, target_opening
    return np.array(q_commanded), np.array(gripper), arm.home.copy()


def write_demo_dataset(
    root,
    action_names,
    cameras=("primary", "wrist"),
    episodes=4,
    frames=20,
    size=32,
    state_dim=7,
    seed=0,
    action_fn=None,
    objects=0,
    instructions=("stack the small cube on the cuboid", "pick up the cube"),
):
    """A small LeRobot v3 dataset in the layout `collect` writes: random images, smooth actions,
    the `instructions` in turn, one per episode;
    with `objects`, the primary camera's `observation.pixels` too: a TCP slot and that many
    filled object slots at random positions, the rest of MAX_OBJECTS empty."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from uniact_adapt.data.recording import TCP_SLOT, pixel_names

    rng = np.random.default_rng(seed)
    features = {
        f"observation.images.{c}": {"dtype": "video", "shape": (size, size, 3), "names": ["height", "width", "channels"]} for c in cameras
    }
    features["observation.state"] = {"dtype": "float32", "shape": (state_dim,), "names": [f"s{i}" for i in range(state_dim)]}
    features["action"] = {"dtype": "float32", "shape": (len(action_names),), "names": list(action_names)}
    names = pixel_names([TCP_SLOT])
    if objects:
        features["observation.pixels.primary"] = {"dtype": "float32", "shape": (len(names),), "names": names}
    dataset = LeRobotDataset.create("local/test", fps=20, root=root, features=features, use_videos=True)
    # Gripper openings in the interfaces' [0, 1] (open_demos refuses others): the gripper actions,
    # and as many last state entries (the proprio layout ends with one opening per arm).
    grippers = [i for i, name in enumerate(action_names) if name.rsplit(".", 1)[-1] == "gripper"]
    for episode in range(episodes):
        for t in range(frames):
            frame = {k: rng.integers(0, 255, (size, size, 3), dtype=np.uint8) for k in features if k.startswith("observation.images")}
            state = rng.normal(size=state_dim)
            state[state_dim - len(grippers) :] = 1 / (1 + np.exp(-state[state_dim - len(grippers) :]))
            frame["observation.state"] = state.astype(np.float32)
            if objects:
                pixels = np.zeros((len(names) // 3, 3), dtype=np.float32)
                pixels[: 1 + objects] = np.concatenate([rng.uniform(-0.8, 0.8, (1 + objects, 2)), np.ones((1 + objects, 1))], axis=1)
                frame["observation.pixels.primary"] = pixels.reshape(-1)
            action = np.sin(np.arange(len(action_names)) + t / 5.0 + episode)
            action[-1] = float(t < frames // 2)
            action[grippers] = np.clip(action[grippers], 0.0, 1.0)
            if action_fn is not None:
                action = action_fn(episode, t, action)
            frame["action"] = np.asarray(action, dtype=np.float32)
            frame["task"] = instructions[episode % len(instructions)]
            dataset.add_frame(frame)
        dataset.save_episode()
    dataset.finalize()
    return root


SMALL_CAMERA_SIZE = 32


def small_workspace(folder, interface: str = "abs_joint", size: int = SMALL_CAMERA_SIZE):
    """The AIRBOT template with its cameras at size x size (same fields of view): fast to render."""
    import yaml

    from uniact_adapt.scaffold import new_robot
    from uniact_adapt.workspace import load_workspace

    new_robot("airbot", interface=interface, out=folder)
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    for camera in spec["cameras"]:
        scale = size / camera["width"]
        camera["width"] = camera["height"] = size
        camera["intrinsics"] = {key: value * scale for key, value in camera["intrinsics"].items()}
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    return load_workspace(folder)


def as_follower(vectors: np.ndarray) -> np.ndarray:
    """AIRBOT states or absolute joint actions of ours (..., 7) in a LeRobot follower's layout:
    `<joint>.pos` in degrees in reverse order, then `gripper.pos` from 0 (closed) to 100 (open)."""
    return np.concatenate([np.degrees(vectors[..., 5::-1]), vectors[..., 6:] * 100], axis=-1)


def from_follower(vectors: np.ndarray) -> np.ndarray:
    """The inverse of as_follower."""
    return np.concatenate([np.radians(vectors[..., 5::-1]), vectors[..., 6:] / 100], axis=-1)


def follower_like_dataset(root, size: int = SMALL_CAMERA_SIZE):
    """Two AIRBOT expert episodes of ours (collected into root/ours), and the same states and actions
    written through LeRobot's own API in a follower's layout (as_follower) into root/theirs, with
    cameras `front` and `hand`. Returns (workspace, our episodes' columns, theirs, joint names)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.data.reading import episode_columns
    from uniact_adapt.data.recording import open_dataset

    workspace = small_workspace(root / "airbot", size=size)
    ours = root / "ours"
    collect(workspace, ours, CollectConfig(episodes=2, cameras=["primary", "wrist"], dart_noise=0.0), progress=False)
    episodes = episode_columns(open_dataset(ours), ["observation.state", "action"])
    joints = workspace.robot.arms[0].joints
    names = [f"{joint}.pos" for joint in reversed(joints)] + ["gripper.pos"]
    vector = {"dtype": "float32", "shape": (7,), "names": names}
    image = {"dtype": "video", "shape": (size, size, 3), "names": ["height", "width", "channels"]}
    features = {"observation.images.front": image, "observation.images.hand": image, "observation.state": vector, "action": vector}
    dataset = LeRobotDataset.create("someone/so_follower_like", fps=20, root=root / "theirs", features=features, use_videos=True)
    rng = np.random.default_rng(0)
    for columns in episodes:
        states, actions = (as_follower(columns[key]).astype(np.float32) for key in ("observation.state", "action"))
        for state, action in zip(states, actions):
            frame = {
                key: rng.integers(0, 255, (size, size, 3), dtype=np.uint8)
                for key in ("observation.images.front", "observation.images.hand")
            }
            dataset.add_frame({**frame, "observation.state": state, "action": action, "task": "stack the small cube on the cuboid"})
        dataset.save_episode()
    dataset.finalize()
    return workspace, episodes, root / "theirs", joints


def map_follower_like(workspace, joints, joint_scale=None, **changes):
    """The workspace with features.yaml mapping the follower-like dataset onto ours (joints from
    degrees unless joint_scale says otherwise, the gripper from 0-100); `changes` replace fields."""
    import yaml

    from uniact_adapt.data.features import DEGREES
    from uniact_adapt.workspace import FEATURES_FILE, load_workspace

    scale = DEGREES if joint_scale is None else joint_scale
    dimensions = [{"name": f"{joint}.pos", "scale": scale} for joint in joints] + [{"name": "gripper.pos", "scale": 0.01}]
    mapping = {
        "cameras": {"primary": "observation.images.front", "wrist": "observation.images.hand"},
        "state_dimensions": dimensions,
        "action_dimensions": dimensions,
        **changes,
    }
    (workspace.root / FEATURES_FILE).write_text(yaml.safe_dump(mapping, sort_keys=False))
    return load_workspace(workspace.root)


@pytest.fixture()
def airbot_workspace(tmp_path):
    from uniact_adapt.scaffold import new_robot
    from uniact_adapt.workspace import load_workspace

    return load_workspace(new_robot("airbot", out=tmp_path / "airbot"))


@pytest.fixture(scope="session")
def demo_dataset(tmp_path_factory):
    names = [f"joint{i}" for i in range(1, 7)] + ["gripper"]
    return write_demo_dataset(tmp_path_factory.mktemp("demos") / "airbot_demos", names)


@pytest.fixture(autouse=True)
def feature_cache_dir(tmp_path, monkeypatch):
    """Every test gets its own feature cache, never the user's."""
    monkeypatch.setenv("UNIACT_ADAPT_CACHE", str(tmp_path / "feature-cache"))
    return tmp_path / "feature-cache"


def lerobot_policy(folder):
    """What `--policy.path=FOLDER` gives a LeRobot script: the plugin found among the installed
    distributions, the type resolved by name, the policy and its processors loaded from the folder."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    config = PreTrainedConfig.from_pretrained(folder)
    assert config.type == "uniact"
    policy = get_policy_class(config.type).from_pretrained(folder, config=config)
    preprocessor, postprocessor = make_pre_post_processors(config, pretrained_path=str(folder))
    return policy, preprocessor, postprocessor


@pytest.fixture(scope="session")
def random_extractor():
    from uniact_adapt.extractors.registry import random_mini

    return random_mini(seed=0)
