"""collect → LeRobot dataset → relabel → replay, resume and interruption, and the bad inputs."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import av
import numpy as np
import pytest
from conftest import SMALL_CAMERA_SIZE as SIZE
from conftest import small_workspace
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from typer.testing import CliRunner

from benchmarks.privileged_bc import replayed_inputs
from uniact_adapt.collect import CollectConfig, collect, dart_joint_stds
from uniact_adapt.data.reading import episode_columns
from uniact_adapt.data.recording import open_dataset, read_info, recover
from uniact_adapt.data.relabel import relabel
from uniact_adapt.errors import UniactError
from uniact_adapt.interfaces import RobotInterface
from uniact_adapt.replay import replay
from uniact_adapt.scaffold import new_robot
from uniact_adapt.workspace import load_workspace
from uniact_adapt_cli import sim_commands  # noqa: F401  (registers the commands on `app`)
from uniact_adapt_cli.app import app

INTERFACES = ["abs_joint", "rel_joint", "abs_eef", "rel_eef"]


def columns(root: Path, keys=("action", "commanded.joints")) -> list[dict[str, np.ndarray]]:
    return episode_columns(open_dataset(root), list(keys))


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def workspaces(tmp_path_factory):
    root = tmp_path_factory.mktemp("workspaces")
    return {name: small_workspace(root / name, name) for name in INTERFACES}


@pytest.fixture(scope="module")
def dataset(workspaces, tmp_path_factory):
    """Three easy episodes with both cameras, committed in two batches; plain demos (no DART noise),
    whose actions are the commands that were executed."""
    out = tmp_path_factory.mktemp("datasets") / "stack"
    report = collect(workspaces["abs_joint"], out, CollectConfig(episodes=3, commit_every=2, dart_noise=0.0), progress=False)
    assert (report.episodes, report.new_episodes, report.failures, report.attempts) == (3, 3, 0, 3)
    return out


def test_dataset_loads_offline_with_stats_and_named_features(dataset, workspaces):
    spec = workspaces["abs_joint"].robot
    loaded = LeRobotDataset("uniact-adapt/stack", root=dataset, video_backend="pyav")
    assert loaded.num_episodes == 3 and loaded.meta.robot_type == "airbot" and loaded.fps == 20
    features = loaded.meta.features
    assert features["observation.images.primary"]["dtype"] == "video"
    assert features["observation.images.wrist"]["shape"] == (SIZE, SIZE, 3)
    assert features["observation.state"]["names"] == spec.arms[0].joints + ["gripper"]
    assert features["observation.tcp_pose"]["names"] == ["x", "y", "z", "qx", "qy", "qz", "qw"]
    assert features["commanded.joints"]["names"] == spec.arms[0].joints
    for camera in ("primary", "wrist"):
        names = features[f"observation.pixels.{camera}"]["names"]
        assert names[:6] == ["tcp.x", "tcp.y", "tcp.present", "object0.x", "object0.y", "object0.present"]
    assert features["action"]["names"] == RobotInterface("abs_joint", spec).action_names
    for key in ("observation.images.primary", "observation.state", "commanded.joints", "action"):
        assert {"mean", "std", "min", "max", "q01", "q99"} <= set(loaded.meta.stats[key])
    for camera in ("primary", "wrist"):  # every frame encoded: the streaming encoder dropped none
        encoded = 0
        for video in (dataset / "videos" / f"observation.images.{camera}").rglob("*.mp4"):
            with av.open(str(video)) as container:
                encoded += container.streams.video[0].frames
        assert encoded == loaded.num_frames
    frame = loaded[0]
    assert frame["observation.images.wrist"].shape == (3, SIZE, SIZE)
    assert frame["task"] == "stack the small cube on the cuboid"
    assert frame["observation.state"][:6].numpy() == pytest.approx(spec.arms[0].home, abs=1e-3)
    info = read_info(dataset)
    assert [e.seed for e in info.episodes] == [0, 1, 2] and info.interface == "abs_joint"
    assert info.episodes[0].start_joints == pytest.approx(spec.arms[0].home)
    assert (dataset / "meta" / "robot.urdf").is_file()
    assert not any(p.name.startswith(".") for p in dataset.parent.iterdir()), "no staging copy left behind"


def test_abs_joint_actions_are_the_commanded_targets(dataset):
    for episode in columns(dataset, ["action", "commanded.joints", "commanded.gripper"]):
        assert np.array_equal(episode["action"][:, :6], episode["commanded.joints"])
        assert np.array_equal(episode["action"][:, 6:], episode["commanded.gripper"])
        assert 100 <= len(episode["action"]) <= 170


def test_relabel_then_replay_succeeds_through_every_interface(dataset, workspaces, tmp_path):
    source = columns(dataset)
    start = np.array(read_info(dataset).episodes[0].start_joints)
    for name in INTERFACES:
        out = tmp_path / name
        report = relabel(dataset, name, out, progress=False)
        assert (report.interface, report.source_interface, report.episodes) == (name, "abs_joint", 3)
        relabelled = open_dataset(out)
        assert relabelled.meta.features["action"]["names"] == RobotInterface(name, workspaces[name].robot).action_names
        actions = columns(out)
        assert np.array_equal(actions[0]["commanded.joints"], source[0]["commanded.joints"])
        assert np.array(relabelled.meta.stats["action"]["mean"]) == pytest.approx(
            np.concatenate([e["action"] for e in actions]).mean(axis=0), abs=1e-5
        )
        if name == "rel_joint":  # deltas that add up to the commanded trajectory
            assert start + np.cumsum(actions[0]["action"][:, :6], axis=0) == pytest.approx(source[0]["commanded.joints"], abs=1e-4)
        result = replay(out, workspaces[name], progress=False)
        assert (result.episodes, result.successes) == (3, 3), name


def test_parallel_and_resumed_collection_reproduce_a_serial_run(dataset, workspaces, tmp_path):
    out = tmp_path / "parallel"
    collect(workspaces["abs_joint"], out, CollectConfig(episodes=2, workers=2, dart_noise=0.0), progress=False)
    report = collect(workspaces["abs_joint"], out, CollectConfig(episodes=3), resume=True, progress=False)
    assert (report.episodes, report.new_episodes) == (3, 1)
    for ours, reference in zip(columns(out), columns(dataset)):
        assert np.array_equal(ours["action"], reference["action"])
    again = collect(workspaces["abs_joint"], out, CollectConfig(episodes=3), resume=True, progress=False)
    assert again.new_episodes == 0


def test_dart_noise_level_is_metres_at_the_tcp(tmp_path):
    """The per-joint standard deviation moves the TCP by the asked level (root mean square), on a
    small arm and a large one alike."""
    rng = np.random.default_rng(0)
    for robot in ("airbot", "kuka_iiwa"):
        workspace = load_workspace(new_robot(robot, out=tmp_path / robot))
        kinematics, home = workspace.kinematics(), workspace.robot.arms[0].home
        stds = dart_joint_stds(kinematics, np.asarray(home), 0.01)
        arm = kinematics.arms[0]
        origin = arm.fk(home)[0]
        moves = [np.linalg.norm(arm.fk(home + rng.normal(0.0, 1.0, len(home)) * stds)[0] - origin) for _ in range(400)]
        assert np.sqrt(np.mean(np.square(moves))) == pytest.approx(0.01, rel=0.15), robot


def test_dart_executes_perturbed_commands_and_records_the_experts_actions(dataset, workspaces, tmp_path):
    """With --dart-noise the arm follows the expert's commands plus a smooth offset of about the
    asked size, none while the gripper command moves (the gripper itself untouched), and the
    actions are still the expert's. Replay re-executes what was executed; relabel keeps the
    expert's corrections: in rel_joint each action goes from the command in force to the expert's."""
    workspace = workspaces["abs_joint"]
    out = tmp_path / "dart"
    report = collect(workspace, out, CollectConfig(episodes=2, cameras=[], dart_noise=0.02), progress=False)
    assert report.episodes == 2 and read_info(out).dart_noise == 0.02
    plain = columns(dataset, ["action", "commanded.joints", "commanded.gripper", "observation.state"])
    noisy = columns(out, ["action", "commanded.joints", "commanded.gripper", "observation.state"])
    seeds = [e.seed for e in read_info(out).episodes]
    assert seeds == [e.seed for e in read_info(dataset).episodes][:2]
    for clean, perturbed in zip(plain, noisy):
        assert np.array_equal(perturbed["action"], clean["action"])  # the same expert, seed for seed
        offsets = perturbed["commanded.joints"] - perturbed["action"][:, :6]
        assert 0.01 < offsets.std() < 0.05  # 2 cm at the AIRBOT's TCP is about 0.03 rad per joint
        gripper_moves = np.flatnonzero(np.diff(perturbed["action"][:, 6]) != 0) + 1
        assert len(gripper_moves) > 5 and np.abs(offsets[gripper_moves]).max() < 1e-6
        # Smooth, so the arm follows them off the expert's path: per tick an offset changes by well
        # under its size (white noise would change by sqrt(2) times its size).
        assert np.abs(np.diff(offsets, axis=0)).mean() < 0.6 * np.abs(offsets).mean()
        assert np.abs(perturbed["observation.state"][:, :6] - clean["observation.state"][:, :6]).max() > 0.02
        assert np.array_equal(perturbed["commanded.gripper"], clean["commanded.gripper"])
    again = tmp_path / "dart-again"
    collect(workspace, again, CollectConfig(episodes=1, cameras=[], dart_noise=0.02), progress=False)
    assert np.array_equal(columns(again)[0]["commanded.joints"], noisy[0]["commanded.joints"])  # a pure function of the seed
    # A DART dataset from a version that did not record the expert.* columns is not appended to.
    older = shutil.copytree(again, tmp_path / "dart-older-version")
    info_json = json.loads((older / "meta" / "info.json").read_text())
    info_json["features"] = {key: value for key, value in info_json["features"].items() if not key.startswith("expert.")}
    (older / "meta" / "info.json").write_text(json.dumps(info_json))
    with pytest.raises(
        UniactError,
        match=r"cannot resume .*dart-older-version: its columns differ \(this run records "
        r"expert.gripper, expert.joints, which it lacks\)",
    ):
        collect(workspace, older, CollectConfig(episodes=2, cameras=[], dart_noise=0.02), resume=True, progress=False)
    assert len(read_info(older).episodes) == 1
    # Without the option, task.yaml's level (new-robot writes 0.01 m for a one-arm robot).
    assert workspace.task.dart_noise == 0.01
    collect(workspace, tmp_path / "default", CollectConfig(episodes=1, cameras=[]), progress=False)
    assert read_info(tmp_path / "default").dart_noise == 0.01
    with pytest.raises(UniactError, match="recorded with dart_noise 0.02, this run asks for 0.05"):
        collect(workspace, out, CollectConfig(episodes=3, dart_noise=0.05), resume=True, progress=False)
    assert (replay(out, workspace, progress=False).successes, replay(out, workspace, progress=False).episodes) == (2, 2)
    # The privileged benchmark's replay too: its object poses belong to the recorded frames, where
    # the expert's actions replayed instead drift the arm by about the noise.
    env = workspace.sim_env(read_info(out).task, read_info(out).variant, cameras=[])
    try:
        inputs, _, joint_error = replayed_inputs(env, workspace, out, open_dataset(out), read_info(out))
        first = read_info(out).episodes[0]
        observation, drift = env.reset(first.seed, np.array(first.start_joints)), 0.0
        for action, state in zip(noisy[0]["action"], noisy[0]["observation.state"]):
            drift = max(drift, np.abs(observation.state[:6] - state[:6]).max())
            observation = env.step(action).observation
    finally:
        env.close()
    assert len(inputs) == sum(len(episode["action"]) for episode in noisy) and joint_error < 0.01 < drift
    relabel(out, "rel_joint", tmp_path / "relabelled", progress=False)
    starts = [np.array(e.start_joints) for e in read_info(out).episodes]
    for episode, source, start in zip(columns(tmp_path / "relabelled", ["action", "commanded.joints", "expert.joints"]), noisy, starts):
        in_force = np.vstack([start[None], source["commanded.joints"][:-1]])
        assert in_force + episode["action"][:, :6] == pytest.approx(episode["expert.joints"], abs=1e-5)
        assert not np.allclose(episode["action"][:, :6], np.diff(np.vstack([start[None], source["commanded.joints"]]), axis=0), atol=1e-3)
    assert replay(tmp_path / "relabelled", workspaces["rel_joint"], progress=False).successes == 2


INTERRUPTED_RUN = """
import sys
from uniact_adapt.collect import CollectConfig, collect
from uniact_adapt.workspace import load_workspace
collect(load_workspace(sys.argv[1]), sys.argv[2], CollectConfig(episodes=6, commit_every=1, cameras=["primary"]), progress=False)
"""


def test_a_killed_run_leaves_a_loadable_dataset_that_resumes(workspaces, tmp_path):
    out = tmp_path / "killed"
    run = subprocess.Popen([sys.executable, "-c", INTERRUPTED_RUN, str(workspaces["abs_joint"].root), str(out)])
    try:
        deadline = time.monotonic() + 120
        while not (out / "meta" / "uniact.json").exists():
            assert run.poll() is None and time.monotonic() < deadline, "the run ended before its first commit"
            time.sleep(0.02)
        time.sleep(0.3)  # into the next episode or commit
        os.kill(run.pid, signal.SIGKILL)
        run.wait()
    finally:
        run.kill()
    kept = len(read_info(out).episodes)
    assert 1 <= kept < 6
    assert LeRobotDataset("uniact-adapt/killed", root=out, video_backend="pyav").num_episodes == kept
    report = collect(workspaces["abs_joint"], out, CollectConfig(episodes=kept + 1), resume=True, progress=False)
    assert report.episodes == kept + 1 and [e.seed for e in read_info(out).episodes] == list(range(kept + 1))
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_recover_finishes_or_discards_an_interrupted_swap(tmp_path):
    root, staging, previous = tmp_path / "ds", tmp_path / ".ds.staging", tmp_path / ".ds.previous"
    # Killed between the two renames: the staging copy is complete and becomes the dataset.
    staging.mkdir()
    (staging / "new").write_text("new")
    previous.mkdir()
    recover(root)
    assert (root / "new").read_text() == "new" and not staging.exists() and not previous.exists()
    # Killed while staging: the copy is dropped and the dataset stays as it was.
    staging.mkdir()
    (staging / "half").write_text("half")
    recover(root)
    assert sorted(p.name for p in root.iterdir()) == ["new"] and not staging.exists()
    # Killed while deleting the old dataset: only the leftovers go.
    previous.mkdir()
    recover(root)
    assert not previous.exists() and (root / "new").exists()


def test_bad_input_is_refused_and_loses_nothing(dataset, workspaces, tmp_path):
    workspace = workspaces["abs_joint"]
    before = snapshot(dataset)
    with pytest.raises(UniactError, match="already exists; pass --resume"):
        collect(workspace, dataset, CollectConfig(episodes=4), progress=False)
    with pytest.raises(UniactError, match="recorded with variant 'easy', this run asks for 'hard'"):
        collect(workspace, dataset, CollectConfig(episodes=4, variant="hard"), resume=True, progress=False)
    assert snapshot(dataset) == before
    with pytest.raises(UniactError, match="unknown task 'juggle'"):
        collect(workspace, tmp_path / "new", CollectConfig(episodes=1, task="juggle"), progress=False)
    bimanual = load_workspace(new_robot("airbot_bimanual", out=tmp_path / "bimanual"))
    with pytest.raises(UniactError, match=r"task 'stack_cube' cannot run on robot 'airbot_bimanual': it needs 1 arm\(s\)"):
        collect(bimanual, tmp_path / "new", CollectConfig(episodes=1, task="stack_cube"), progress=False)
    assert not (tmp_path / "new").exists()
    with pytest.raises(UniactError, match="holds abs_joint actions but workspace .* uses rel_eef; convert it with `uniact-adapt relabel"):
        replay(dataset, workspaces["rel_eef"], progress=False)
    with pytest.raises(UniactError, match="unknown interface 'abs_jonit'; valid: abs_joint"):
        relabel(dataset, "abs_jonit", tmp_path / "relabelled", progress=False)
    with pytest.raises(UniactError, match="2-arm robots"):
        relabel(dataset, "bimanual_abs_joint", tmp_path / "relabelled", progress=False)
    with pytest.raises(UniactError, match="already exists"):
        relabel(dataset, "rel_joint", dataset, progress=False)
    with pytest.raises(UniactError, match="not a LeRobot v3 dataset"):
        replay(tmp_path, workspace, progress=False)
    assert snapshot(dataset) == before and not (tmp_path / "relabelled").exists()


def test_cli_prints_one_json_object_and_writes_videos(dataset, workspaces, tmp_path):
    runner = CliRunner()
    root = str(workspaces["abs_joint"].root)
    result = runner.invoke(
        app,
        [
            "collect",
            root,
            "--episodes",
            "1",
            "--out",
            str(tmp_path / "one"),
            "--cameras",
            "primary",
            "--variant",
            "hard",
            "--video",
            str(tmp_path / "one.gif"),
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert (report["episodes"], report["failures"], report["success_rate"]) == (1, 0, 1.0)
    assert report["video"] == str(tmp_path / "one.gif") and (tmp_path / "one.gif").is_file()
    assert read_info(tmp_path / "one").variant == "hard"

    result = runner.invoke(app, ["replay", str(dataset), root, "--episodes", "2", "--video", str(tmp_path / "replay.mp4"), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout) | {"seconds": 0} == {
        "dataset": str(dataset),
        "interface": "abs_joint",
        "episodes": 2,
        "successes": 2,
        "success_rate": 1.0,
        "failed_episodes": [],
        "seconds": 0,
        "video": str(tmp_path / "replay.mp4"),
    }
    with av.open(str(tmp_path / "replay.mp4")) as container:
        frame = next(container.decode(video=0))
        assert (frame.height, frame.width) == (SIZE, 2 * SIZE)  # both cameras side by side
        assert container.streams.video[0].frames == sum(len(e["action"]) for e in columns(dataset)[:2])

    result = runner.invoke(app, ["relabel", str(dataset), "--interface", "rel_eef", "--out", str(tmp_path / "eef"), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["interface"] == "rel_eef"


def test_cli_errors_are_one_line_with_exit_status_1(dataset, workspaces):
    result = subprocess.run(
        [sys.executable, "-m", "uniact_adapt_cli.main", "replay", str(dataset), str(workspaces["abs_eef"].root)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
    assert "holds abs_joint actions" in result.stderr


@pytest.mark.slow
def test_default_resolution_collection_replays_through_every_interface(tmp_path):
    """Ten hard episodes at the template's 128 x 128, two workers, then every interface."""
    workspace = load_workspace(new_robot("airbot", out=tmp_path / "airbot"))
    out = tmp_path / "demos"
    report = collect(workspace, out, CollectConfig(episodes=10, variant="hard", cameras=["primary"], workers=2), progress=False)
    assert report.episodes == 10 and report.success_rate >= 0.9
    for name in INTERFACES:
        relabel(out, name, tmp_path / name, progress=False)
        target = load_workspace(new_robot("airbot", interface=name, out=tmp_path / f"ws_{name}"))
        assert replay(tmp_path / name, target, progress=False).success_rate >= 0.9, name


def test_a_relative_head_on_dart_demos_learns_chunks_that_undo_the_perturbation_once(workspaces, tmp_path):
    """In a DART collection each recorded rel_joint action leads from the perturbed command in force
    to the expert's command. A chunk built of those would undo the offset at every step; the
    chunk a head trains on undoes it in its first step and then follows the expert's path, so
    executed from the command in force it lands on the expert's commands."""
    from uniact_adapt.training.demos import action_chunks, open_demos

    workspace = workspaces["rel_joint"]
    out = tmp_path / "dart-rel"
    collect(workspace, out, CollectConfig(episodes=1, dart_noise=0.02), progress=False)
    demos = open_demos(out, workspace)
    assert demos.later_actions is not None
    recorded = columns(out, ["commanded.joints", "expert.joints"])[0]
    start = np.array(read_info(out).episodes[0].start_joints)
    in_force = np.vstack([start[None], recorded["commanded.joints"][:-1]])
    chunk = 8
    targets, past_end = action_chunks(demos.actions, demos.episode_index, chunk, demos.later_actions)
    naive, _ = action_chunks(demos.actions, demos.episode_index, chunk)
    frames = np.flatnonzero(~past_end[:, -1])
    reached = in_force[frames] + targets[frames, :, :6].sum(axis=1)
    np.testing.assert_allclose(reached, recorded["expert.joints"][frames + chunk - 1], atol=1e-4)
    overshoot = in_force[frames] + naive[frames, :, :6].sum(axis=1) - recorded["expert.joints"][frames + chunk - 1]
    assert np.abs(overshoot).max() > 0.02  # what the recorded actions alone would have taught
    # Absolute targets do not depend on the command in force: their chunks are the recorded actions.
    relabel(out, "abs_joint", tmp_path / "dart-abs", progress=False)
    assert open_demos(tmp_path / "dart-abs", workspaces["abs_joint"]).later_actions is None


def test_image_embedding_is_skipped_only_for_datasets_without_image_features():
    """lerobot embeds image bytes into every row it saves; a dataset of videos has none to embed, so
    the writer skips that pass, but a dataset with an image feature keeps it (its rows would lose
    their images otherwise)."""
    from types import SimpleNamespace

    from lerobot.datasets import lerobot_dataset

    from uniact_adapt.data.recording import _no_image_embedding

    original = lerobot_dataset.embed_images
    videos = SimpleNamespace(features={"observation.images.primary": {"dtype": "video"}, "action": {"dtype": "float32"}})
    images = SimpleNamespace(features={"observation.images.primary": {"dtype": "image"}})
    with _no_image_embedding(videos):
        assert lerobot_dataset.embed_images is not original and lerobot_dataset.embed_images("episode") == "episode"
    with _no_image_embedding(images):
        assert lerobot_dataset.embed_images is original
    assert lerobot_dataset.embed_images is original
