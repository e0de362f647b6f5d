"""Head training on cached features: results, cache keying, exact resume, kill -9, 2 processes, bad data,
and the policy giving its head the inputs the cache trained it on."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import TWO_CPU_PROCESSES, write_demo_dataset
from safetensors.torch import load_file

from uniact_adapt.errors import UniactError
from uniact_adapt.heads.checkpoint import load_head
from uniact_adapt.training.demos import action_chunks, split_episodes
from uniact_adapt.training.trainer import TrainConfig, train_head

QUICK = dict(steps=40, batch_size=16, checkpoint_every=20, validate_every=20)


def weights(folder: Path, name: str = "airbot_abs_joint") -> dict[str, torch.Tensor]:
    return load_file(folder / f"{name}.safetensors")


def test_training_fits_the_demos_and_saves_a_complete_head(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    result = train_head(
        airbot_workspace,
        demo_dataset,
        tmp_path / "heads",
        random_extractor,
        TrainConfig(steps=600, batch_size=32, lr=1e-3, validate_every=200),
        progress=False,
    )
    curves = (tmp_path / "heads" / "airbot_abs_joint.curves.csv").read_text().splitlines()
    first_loss = float(curves[1].split(",")[1])
    assert result.train_loss < 0.3 * first_loss
    assert (tmp_path / "heads" / "airbot_abs_joint.curves.png").read_bytes()[:4] == b"\x89PNG"
    head, metadata, _ = load_head(tmp_path / "heads", "airbot_abs_joint")
    assert metadata.robot == "airbot" and metadata.interface == "abs_joint"
    assert metadata.normalization.mode == "mean_std" and metadata.extractor == random_extractor.identity()
    assert metadata.normalization.action["offset"][-1] == 0.5  # the gripper is mapped [0, 1] → [-1, 1]
    assert result.episodes == 4 and result.frames == 80 and result.validation_loss is not None


def test_feature_cache_is_reused_and_invalidated_by_data_or_weights(
    airbot_workspace, demo_dataset, random_extractor, tmp_path, feature_cache_dir
):
    config = TrainConfig(steps=2, batch_size=8)
    first = train_head(airbot_workspace, demo_dataset, tmp_path / "a", random_extractor, config, progress=False)
    second = train_head(airbot_workspace, demo_dataset, tmp_path / "b", random_extractor, config, progress=False)
    assert not first.cache_hit and second.cache_hit
    edited = tmp_path / "edited"
    shutil.copytree(demo_dataset, edited)
    info = json.loads((edited / "meta" / "info.json").read_text())
    (edited / "meta" / "info.json").write_text(json.dumps(info, indent=1))  # same meaning, new bytes
    assert not train_head(airbot_workspace, edited, tmp_path / "c", random_extractor, config, progress=False).cache_hit
    from uniact_adapt.extractors.registry import random_mini

    other = random_mini(seed=1)
    assert not train_head(airbot_workspace, demo_dataset, tmp_path / "d", other, config, progress=False).cache_hit
    assert len(list(feature_cache_dir.glob("*.safetensors"))) == 3


def test_damaged_cache_is_refused_with_the_way_out(airbot_workspace, demo_dataset, random_extractor, tmp_path, feature_cache_dir):
    config = TrainConfig(steps=2, batch_size=8)
    train_head(airbot_workspace, demo_dataset, tmp_path / "a", random_extractor, config, progress=False)
    cache_file = next(feature_cache_dir.glob("*.safetensors"))
    cache_file.write_bytes(cache_file.read_bytes()[:100])
    with pytest.raises(UniactError, match="stale or damaged; delete it \\(or pass --rebuild-cache\\)"):
        train_head(airbot_workspace, demo_dataset, tmp_path / "b", random_extractor, config, progress=False)
    assert not (tmp_path / "b").exists()
    result = train_head(airbot_workspace, demo_dataset, tmp_path / "b", random_extractor, config, progress=False, rebuild_cache=True)
    assert not result.cache_hit


@pytest.mark.parametrize(
    "augmentation", [{"proprio_noise": 0.0}, {"proprio_noise": 0.05}, {"feature_crops": 2}, {"universal_action_dropout": 0.5}]
)
def test_resume_continues_exactly(airbot_workspace, demo_dataset, random_extractor, tmp_path, augmentation):
    workspace = airbot_workspace
    assert workspace.head.use_proprio  # the default MLP recipe reads proprio, so the noise applies
    config = {**QUICK, **augmentation}
    straight = tmp_path / "straight"
    train_head(workspace, demo_dataset, straight, random_extractor, TrainConfig(**config), progress=False)
    split = tmp_path / "split"
    train_head(workspace, demo_dataset, split, random_extractor, TrainConfig(**config), progress=False)
    # Rewind the split run to its step-20 state, as if it had been killed there.
    state = split / ".train_state" / "airbot_abs_joint"
    half = tmp_path / "half"
    train_head(workspace, demo_dataset, half, random_extractor, TrainConfig(**{**config, "steps": 20}), progress=False)
    shutil.rmtree(state)
    shutil.copytree(half / ".train_state" / "airbot_abs_joint", state)
    (split / "airbot_abs_joint.json").unlink()
    train_head(workspace, demo_dataset, split, random_extractor, TrainConfig(**config), progress=False, resume=True)
    for key, value in weights(straight).items():
        torch.testing.assert_close(weights(split)[key], value, rtol=0, atol=0)


def test_proprio_noise_perturbs_training_batches_only():
    from uniact_adapt.heads.base import HeadOutput
    from uniact_adapt.heads.config import HeadConfig
    from uniact_adapt.training.trainer import Augmentation, TrainingTensors, _loss_of

    seen = []

    class Recorder(torch.nn.Module):
        def forward(self, vision, u, proprio, targets, past_end):
            seen.append(proprio)
            return HeadOutput(actions=targets)

    frames, scale = 4000, torch.tensor([0.5, 0.01])  # rad per normalized unit of each proprio dimension
    tensors = TrainingTensors(
        vision=torch.zeros(frames, 1, 1, 4),
        u=torch.zeros(frames, 8),
        proprio=torch.zeros(frames, 2),
        targets=torch.zeros(frames, 4, 3),
        past_end=torch.zeros(frames, 4, dtype=torch.bool),
    )
    head = HeadConfig()
    index = torch.arange(frames)
    offset = torch.randn(frames, 2, generator=torch.Generator().manual_seed(0)) * (0.05 / scale)
    _loss_of(Recorder(), tensors, index, head, Augmentation(images=None, proprio_offset=offset))
    _loss_of(Recorder(), tensors, index, head)  # validation batches are never perturbed
    torch.testing.assert_close(seen[0], tensors.proprio + offset)
    assert torch.equal(seen[1], tensors.proprio)


def test_universal_action_dropout_zeroes_u_of_training_samples_only(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    """Dropout 1 zeroes every sample's u*, so it trains the very head --no-universal-action trains
    (same batches, noise and weights); dropout 0.5 trains another one; validation reads u* whole."""

    def trained(name: str, **options) -> tuple[dict[str, torch.Tensor], float]:
        config = TrainConfig(**{**QUICK, "proprio_noise": 0.05, **options})
        result = train_head(airbot_workspace, demo_dataset, tmp_path / name, random_extractor, config, progress=False)
        return weights(tmp_path / name), result.train_loss

    without_u, loss_without_u = trained("without", universal_action=False)
    all_dropped, loss_all_dropped = trained("all", universal_action_dropout=1.0)
    half_dropped, _ = trained("half", universal_action_dropout=0.5)
    for key, value in without_u.items():
        torch.testing.assert_close(all_dropped[key], value, rtol=0, atol=0)
    assert loss_all_dropped == loss_without_u
    assert any(not torch.equal(half_dropped[key], value) for key, value in without_u.items())

    from uniact_adapt.heads.base import HeadOutput
    from uniact_adapt.heads.config import HeadConfig
    from uniact_adapt.training.trainer import Augmentation, TrainingTensors, _loss_of

    seen = []

    class Recorder(torch.nn.Module):
        def forward(self, vision, u, proprio, targets, past_end):
            seen.append(u)
            return HeadOutput(actions=targets)

    tensors = TrainingTensors(
        vision=torch.zeros(4, 1, 1, 4),
        u=torch.ones(4, 8),
        proprio=None,
        targets=torch.zeros(4, 4, 3),
        past_end=torch.zeros(4, 4, dtype=torch.bool),
    )
    keep = torch.tensor([True, False, True, False])
    index = torch.arange(4)
    _loss_of(Recorder(), tensors, index, HeadConfig(), Augmentation(images=None, proprio_offset=None, keep_u=keep))
    _loss_of(Recorder(), tensors, index, HeadConfig())  # validation
    assert torch.equal(seen[0].sum(dim=1), keep.float() * 8) and torch.equal(seen[1], tensors.u)


def test_universal_action_dropout_needs_cached_u():
    for conflicting in ({"universal_action": False}, {"extractor_lora_rank": 2}):
        with pytest.raises(ValueError, match="--universal-action-dropout zeroes cached u\\* of some samples"):
            TrainConfig(universal_action_dropout=0.5, **conflicting)
    with pytest.raises(ValueError, match="less than or equal to 1"):
        TrainConfig(universal_action_dropout=1.5)
    # Records of runs made before the option (benchmark keys, saved training states) hold no such field.
    assert (
        "universal_action_dropout" not in TrainConfig().model_dump() and "universal_action_dropout" not in TrainConfig().resume_relevant()
    )
    assert TrainConfig.model_validate(TrainConfig(universal_action_dropout=0.5).model_dump()).universal_action_dropout == 0.5


def test_feature_crops_cache_each_frame_and_crops_of_it(airbot_workspace, demo_dataset, random_extractor):
    from uniact_adapt.training import feature_cache
    from uniact_adapt.training.demos import open_demos

    head = airbot_workspace.head
    demos = open_demos(demo_dataset, airbot_workspace, airbot_workspace.interface())
    crops = feature_cache.FeatureCrops(count=2, crop_area=(0.5, 0.6), crop_aspect=(0.75, 1.333), seed=0)
    everything = list(range(len(demos.episodes)))
    plain = feature_cache.compute_features(random_extractor, demos, head, "pooled", everything)
    cropped = feature_cache.compute_features(random_extractor, demos, head, "pooled", everything, crops=crops)
    frames, views = demos.num_frames, len(head.backbone_cameras)
    assert cropped["u"].shape == (frames, 3, 128) and cropped["vision"].shape == (frames, 3, views, 1, 512)
    # Copy 0 is the frame itself; the crops are other images of it, each its own.
    torch.testing.assert_close(cropped["u"][:, 0], plain["u"])
    torch.testing.assert_close(cropped["vision"][:, 0].float(), plain["vision"], rtol=1e-2, atol=1e-3)
    for copy in (1, 2):
        assert (cropped["vision"][:, copy].float() - plain["vision"]).abs().mean() > 0.05 * plain["vision"].abs().mean()
    assert not torch.equal(cropped["vision"][:, 1], cropped["vision"][:, 2])
    # The same crops whichever process caches an episode, so split caching gives the same cache.
    halves = [
        feature_cache.compute_features(random_extractor, demos, head, "pooled", part, crops=crops)
        for part in (everything[::2], everything[1::2])
    ]
    order = torch.argsort(torch.cat([h["index"] for h in halves]))
    assert torch.equal(torch.cat([h["vision"] for h in halves])[order], cropped["vision"][torch.argsort(cropped["index"])])
    # Caches without crops keep their keys; crops of another seed are another cache.
    key, description = feature_cache.cache_key("sha", demos, head, "pooled")
    assert "crops" not in description
    other = dataclasses.replace(crops, seed=1)
    keys = {
        key,
        feature_cache.cache_key("sha", demos, head, "pooled", crops)[0],
        feature_cache.cache_key("sha", demos, head, "pooled", other)[0],
    }
    assert len(keys) == 3


def test_feature_crops_train_on_the_copies_and_validate_on_the_frames():
    from uniact_adapt.heads.base import HeadOutput
    from uniact_adapt.heads.config import HeadConfig
    from uniact_adapt.training.trainer import Augmentation, TrainingTensors, _loss_of

    seen = []

    class Recorder(torch.nn.Module):
        def forward(self, vision, u, proprio, targets, past_end):
            seen.append((vision, u))
            return HeadOutput(actions=targets)

    frames, copies = 6, 3
    # Every copy's features hold its copy number, so what the head reads shows which copy it got.
    marks = torch.arange(copies, dtype=torch.float32).view(1, copies, 1, 1, 1).expand(frames, copies, 2, 1, 4)
    tensors = TrainingTensors(
        vision=marks.half(),
        u=marks[:, :, 0, 0, :1].expand(frames, copies, 8).contiguous(),
        proprio=None,
        targets=torch.zeros(frames, 4, 3),
        past_end=torch.zeros(frames, 4, dtype=torch.bool),
        feature_copies=True,
    )
    index, chosen = torch.tensor([0, 1, 2, 5]), torch.tensor([2, 0, 1, 2])
    _loss_of(Recorder(), tensors, index, HeadConfig(), Augmentation(images=None, proprio_offset=None, feature_copy=chosen))
    _loss_of(Recorder(), tensors, index, HeadConfig())  # validation
    (vision, u), (validation_vision, validation_u) = seen
    assert torch.equal(vision[:, 0, 0, 0].float(), chosen.float()) and torch.equal(u[:, 0], chosen.float())
    assert not validation_vision.float().any() and not validation_u.any()


def test_views_for_a_trained_backbone_are_every_frame_in_dataset_order(airbot_workspace, demo_dataset):
    from uniact_adapt.training.demos import image_bytes, load_views, open_demos

    demos = open_demos(demo_dataset, airbot_workspace)
    views = load_views(demos, ["wrist", "primary"])
    assert views.dtype == torch.uint8 and len(views) == demos.num_frames and len(demos.episodes) > 1
    for frames in demos.episodes:
        for position, camera in enumerate(["wrist", "primary"]):
            assert torch.equal(views[frames, position], image_bytes(demos.episode_images(frames, camera)))


def test_head_yaml_chooses_the_default_recipe():
    from uniact_adapt.heads.config import HeadConfig

    trained, frozen = HeadConfig(vision_backbone="trained"), HeadConfig()
    recipe = TrainConfig.defaults_for(trained)
    assert recipe.train_vision_backbone and (recipe.steps, recipe.batch_size, recipe.crop_area) == (2000, 32, (0.8, 1.0))
    assert TrainConfig.defaults_for(frozen) == TrainConfig()  # steps 10000, batch 128
    assert TrainConfig.defaults_for(trained, train_vision_backbone=False) == TrainConfig()
    assert TrainConfig.defaults_for(frozen, train_vision_backbone=True).steps == 2000
    assert TrainConfig.defaults_for(trained, steps=7, crop_area=None).model_dump() == recipe.model_copy(update={"steps": 7}).model_dump()
    # Feature crops augment cached features: asking for them is asking for the frozen backbone.
    assert TrainConfig.defaults_for(trained, feature_crops=2) == TrainConfig(feature_crops=2)
    act = TrainConfig.defaults_for(HeadConfig(type="act", vision_backbone="trained"))
    assert act.train_vision_backbone and (act.steps, act.batch_size) == (5000, 64)


def test_train_command_takes_the_backbone_from_head_yaml_unless_told(airbot_workspace, demo_dataset, tmp_path):
    from typer.testing import CliRunner

    from uniact_adapt_cli import train_commands  # noqa: F401  (registers the commands on `app`)
    from uniact_adapt_cli.app import app

    assert airbot_workspace.head.vision_backbone == "trained"
    for flags, backbone in [([], "fine-tuned"), (["--frozen-vision-backbone"], "extractor")]:
        out = tmp_path / backbone
        args = ["train", str(airbot_workspace.root), "--dataset", str(demo_dataset), "--extractor", "uniact-mini-random"]
        result = CliRunner().invoke(app, [*args, "--steps", "2", "--batch-size", "4", "--out", str(out), *flags])
        assert result.exit_code == 0, result.output
        assert json.loads((out / "airbot_abs_joint.json").read_text())["vision_backbone"] == backbone


def test_feature_crops_need_cached_features():
    with pytest.raises(ValueError, match="--feature-crops augments cached features"):
        TrainConfig(feature_crops=4, train_vision_backbone=True)
    with pytest.raises(ValueError, match="--feature-crops augments cached features"):
        TrainConfig(feature_crops=4, extractor_lora_rank=2)
    crops = TrainConfig(feature_crops=4, crop_area=(0.8, 1.0), seed=3).crops()
    assert (crops.count, crops.crop_area, crops.seed) == (4, (0.8, 1.0), 3) and TrainConfig().crops() is None


@pytest.mark.parametrize(
    "edit, refused",
    [({"chunk_length": 8}, True), ({"huber_delta": 1.0}, True), ({"execution": "replan"}, False), ({"vision_backbone": "frozen"}, False)],
)
def test_resume_refuses_a_run_of_another_head_config(airbot_workspace, demo_dataset, random_extractor, tmp_path, edit, refused):
    """Another chunk gives tensors of other shapes, another loss the same shapes trained otherwise: both are
    refused before anything loads. The execution mode is the policy's and may change, and the backbone
    default is `train`'s: the run's own setting is what a resume compares."""
    out, config = tmp_path / "h", TrainConfig(steps=2, batch_size=8)
    train_head(airbot_workspace, demo_dataset, out, random_extractor, config, progress=False)
    edited = dataclasses.replace(airbot_workspace, head=airbot_workspace.head.model_copy(update=edit))
    longer = config.model_copy(update={"steps": 4})
    if refused:
        with pytest.raises(UniactError, match="saved run trained another head.yaml; start a new --out"):
            train_head(edited, demo_dataset, out, random_extractor, longer, progress=False, resume=True)
    else:
        assert train_head(edited, demo_dataset, out, random_extractor, longer, progress=False, resume=True).steps == 4


def test_resuming_a_finished_run_returns_its_record(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    """A rerun with --resume of a finished training trains nothing and keeps what that training
    recorded (its times above all); extending it counts only the steps it adds."""
    out, config = tmp_path / "h", TrainConfig(steps=2, batch_size=8)
    first = train_head(airbot_workspace, demo_dataset, out, random_extractor, config, progress=False)
    record = (out / "airbot_abs_joint.train.json").read_bytes()
    weights_before = (out / "airbot_abs_joint.safetensors").read_bytes()
    assert first.steps_run == 2
    assert train_head(airbot_workspace, demo_dataset, out, random_extractor, config, progress=False, resume=True) == first
    assert (out / "airbot_abs_joint.train.json").read_bytes() == record
    assert (out / "airbot_abs_joint.safetensors").read_bytes() == weights_before
    extended = train_head(
        airbot_workspace, demo_dataset, out, random_extractor, config.model_copy(update={"steps": 5}), progress=False, resume=True
    )
    assert (extended.steps, extended.steps_run) == (5, 3)


def test_existing_head_is_not_overwritten_without_resume(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    train_head(airbot_workspace, demo_dataset, tmp_path / "h", random_extractor, TrainConfig(steps=2, batch_size=8), progress=False)
    before = (tmp_path / "h" / "airbot_abs_joint.safetensors").read_bytes()
    with pytest.raises(UniactError, match="already holds head 'airbot_abs_joint'; pass --resume"):
        train_head(airbot_workspace, demo_dataset, tmp_path / "h", random_extractor, TrainConfig(steps=2, batch_size=8), progress=False)
    assert (tmp_path / "h" / "airbot_abs_joint.safetensors").read_bytes() == before


def cli(*args, env_extra=None, **kwargs):
    env = {**os.environ, "HF_HUB_OFFLINE": "1", **(env_extra or {})}
    return subprocess.Popen(
        [sys.executable, "-m", "uniact_adapt_cli.main", *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs
    )


def test_kill_9_loses_at_most_one_checkpoint_interval(airbot_workspace, demo_dataset, tmp_path):
    """A run killed with SIGKILL resumes from its last checkpoint, and the resumed head equals, weight
    for weight, the head of an uninterrupted run of as many steps."""

    def train(out: Path, steps: int, *extra: str) -> subprocess.Popen:
        return cli(
            "train",
            str(airbot_workspace.root),
            "--dataset",
            str(demo_dataset),
            "--out",
            str(out),
            "--extractor",
            "uniact-mini-random",
            "--steps",
            str(steps),
            "--batch-size",
            "8",
            "--checkpoint-every",
            "50",
            *extra,
        )

    out = tmp_path / "heads"
    process = train(out, 100_000)
    state = out / ".train_state" / "airbot_abs_joint" / "state.json"
    deadline = time.time() + 240
    while time.time() < deadline and not (state.is_file() and json.loads(state.read_text())["step"] >= 100):
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)
    process.wait()
    saved = json.loads(state.read_text())["step"]
    assert saved >= 100 and saved % 50 == 0
    resumed = train(out, saved + 50, "--resume", "--json")
    straight = train(tmp_path / "straight", saved + 50, "--json")  # the feature cache is built: both only train
    records = {}
    for name, run in (("resumed", resumed), ("straight", straight)):
        stdout, stderr = run.communicate(timeout=240)
        assert run.returncode == 0, stderr
        records[name] = json.loads(stdout)
    assert (records["resumed"]["steps"], records["resumed"]["steps_run"]) == (saved + 50, 50)
    assert (records["straight"]["steps"], records["straight"]["steps_run"]) == (saved + 50, saved + 50)
    assert load_head(out, "airbot_abs_joint").metadata.robot == "airbot"
    resumed_weights, straight_weights = weights(out), weights(tmp_path / "straight")
    assert resumed_weights.keys() == straight_weights.keys()
    for key, value in straight_weights.items():
        torch.testing.assert_close(resumed_weights[key], value, rtol=0, atol=0, msg=f"{key} differs after the resume")


def test_two_cpu_processes_match_one(airbot_workspace, demo_dataset, tmp_path):
    common = [
        "train",
        str(airbot_workspace.root),
        "--dataset",
        str(demo_dataset),
        "--extractor",
        "uniact-mini-random",
        "--steps",
        "30",
        "--batch-size",
        "16",
        "--json",
    ]
    single = cli(*common, "--out", str(tmp_path / "one"))
    assert single.wait(timeout=300) == 0, single.stderr.read()
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    launched = subprocess.run(
        [
            *TWO_CPU_PROCESSES,
            *common,
            "--out",
            str(tmp_path / "two"),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert launched.returncode == 0, launched.stderr[-3000:]
    one, two = weights(tmp_path / "one"), weights(tmp_path / "two")
    for key in one:
        torch.testing.assert_close(two[key], one[key], rtol=1e-4, atol=1e-5)


def test_dataset_checks_name_the_problem(airbot_workspace, tmp_path, random_extractor):
    config = TrainConfig(steps=1, batch_size=4)
    short = write_demo_dataset(tmp_path / "short", [f"joint{i}" for i in range(1, 6)] + ["gripper"], episodes=1, frames=4)
    with pytest.raises(UniactError, match=r"has shape \(6,\) but interface abs_joint has 7 dims"):
        train_head(airbot_workspace, short, tmp_path / "h1", random_extractor, config, progress=False)
    renamed = write_demo_dataset(tmp_path / "renamed", [f"q{i}" for i in range(1, 7)] + ["gripper"], episodes=1, frames=4)
    with pytest.raises(UniactError, match="action names differ from interface abs_joint at 0: 'q1' != 'joint1'"):
        train_head(airbot_workspace, renamed, tmp_path / "h2", random_extractor, config, progress=False)
    names = [f"joint{i}" for i in range(1, 7)] + ["gripper"]
    no_wrist = write_demo_dataset(tmp_path / "nowrist", names, cameras=("wrist",), episodes=1, frames=4)
    with pytest.raises(UniactError, match="no camera 'primary' key 'observation.images.primary'"):
        train_head(airbot_workspace, no_wrist, tmp_path / "h3", random_extractor, config, progress=False)

    def nan_at_episode_1_frame_2(episode, t, action):
        return np.full_like(action, np.nan) if (episode, t) == (1, 2) else action

    broken = write_demo_dataset(tmp_path / "nan", names, episodes=2, frames=4, action_fn=nan_at_episode_1_frame_2)
    with pytest.raises(UniactError, match="NaN or inf in episode 1 frame 2"):
        train_head(airbot_workspace, broken, tmp_path / "h4", random_extractor, config, progress=False)
    with pytest.raises(UniactError, match="not a LeRobot v3 dataset"):
        train_head(airbot_workspace, tmp_path, tmp_path / "h5", random_extractor, config, progress=False)
    assert not any((tmp_path / f"h{i}").exists() for i in range(1, 6))


def test_action_chunks_mask_only_past_the_episode_end():
    actions = np.arange(10, dtype=float).reshape(5, 2)
    actions[1] = 0.0  # a real zero action inside the episode
    episode = np.array([0, 0, 0, 1, 1])
    targets, past_end = action_chunks(actions, episode, 3)
    np.testing.assert_array_equal(past_end, [[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 0, 1], [0, 1, 1]])
    np.testing.assert_array_equal(targets[0], actions[0:3])
    np.testing.assert_array_equal(targets[3], [actions[3], actions[4], [0, 0]])
    assert not past_end[0, 1]  # the zero action is a target, not padding


def test_validation_split_is_by_whole_episode():
    train, validation = split_episodes(20, 0.1, seed=0)
    assert len(validation) == 2 and set(train) | set(validation) == set(range(20)) and not set(train) & set(validation)
    assert split_episodes(1, 0.1, seed=0)[1].size == 0


def test_training_the_vision_backbone_stores_it_with_the_head(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    from uniact_adapt.policy import Policy

    frozen = {k: v.clone() for k, v in random_extractor.vision_backbone.state_dict().items()}
    config = TrainConfig(steps=6, batch_size=8, lr=1e-3, train_vision_backbone=True)
    train_head(airbot_workspace, demo_dataset, tmp_path / "heads", random_extractor, config, progress=False)
    _, metadata, backbone = load_head(tmp_path / "heads", "airbot_abs_joint")
    assert metadata.vision_backbone == "fine-tuned"
    assert any(not torch.equal(backbone[k], frozen[k]) for k in frozen)
    after = random_extractor.vision_backbone.state_dict()
    assert all(torch.equal(after[k], v) for k, v in frozen.items())  # the extractor's own backbone is untouched
    policy = Policy.load(airbot_workspace, tmp_path / "heads")
    assert policy.vision_backbone is not policy.extractor.vision_backbone
    for key, value in policy.vision_backbone.state_dict().items():
        torch.testing.assert_close(value, backbone[key])


@pytest.mark.parametrize("pooling, universal_action", [("mean", True), ("grid", True), ("mean", False)])
def test_the_policy_gives_its_head_the_inputs_the_feature_cache_trained_it_on(
    airbot_workspace, demo_dataset, tmp_path, feature_cache_dir, pooling, universal_action
):
    """The frames of a demo, given to the policy as camera observations, reach the head as the cache
    holds them: u* (zeros without it), per-view means in float32 (mean pooling) or every token in
    float16 (grid pooling), and proprio normalized with the head's statistics. On the shipped
    uniact-mini: a random one gives every image the same code, which would hide a wrong camera."""
    from uniact_adapt.data.normalization import Normalizer
    from uniact_adapt.extractors.registry import load_embedded
    from uniact_adapt.policy import Policy
    from uniact_adapt.training.demos import open_demos

    head = airbot_workspace.head.model_copy(update={"mlp": airbot_workspace.head.mlp.model_copy(update={"vision_pooling": pooling})})
    workspace = dataclasses.replace(airbot_workspace, head=head)
    config = TrainConfig(steps=1, batch_size=8, universal_action=universal_action)
    train_head(workspace, demo_dataset, tmp_path / "heads", load_embedded(), config, progress=False)
    (cache_file,) = feature_cache_dir.glob("*.safetensors")
    cached = load_file(cache_file)
    policy = Policy.load(workspace, tmp_path / "heads")
    seen = []
    policy.head.register_forward_pre_hook(lambda module, inputs: seen.append(inputs))
    demos = open_demos(demo_dataset, workspace, workspace.interface())
    frames = demos.episodes[1]
    images = {  # the decoded frames as a camera gives them: uint8 (H, W, 3)
        camera: (demos.episode_images(frames, camera).permute(0, 2, 3, 1) * 255).round().to(torch.uint8).numpy() for camera in head.cameras
    }
    for t, frame in enumerate(frames):
        observation = {"images": {c: images[c][t] for c in head.cameras}, "proprio": demos.proprio[frame]}
        policy.predict_chunk({**observation, "instruction": demos.instructions[frame]})
    vision, u, proprio = (torch.cat(inputs) for inputs in zip(*seen))
    assert len(cached["codes"][frames].unique()) > 1  # u* tells the frames apart
    torch.testing.assert_close(u, cached["u"][frames] if universal_action else torch.zeros_like(cached["u"][frames]))
    if pooling == "mean":
        torch.testing.assert_close(vision.mean(dim=2, keepdim=True), cached["vision"][frames], rtol=1e-5, atol=1e-5)
    else:  # the cache rounds tokens to float16
        torch.testing.assert_close(vision, cached["vision"][frames].float(), rtol=1e-3, atol=1e-3)
    expected = Normalizer(policy.metadata.normalization).normalize_proprio(demos.proprio[frames])
    torch.testing.assert_close(proprio, torch.as_tensor(expected, dtype=torch.float32))


def _bright_pixels(views: torch.Tensor) -> torch.Tensor:
    """(B, V, 3, H, W) → (B·V, H, W) mask of the pixels brighter than half of their image's peak."""
    luma = views.flatten(0, 1).mean(dim=1)
    return luma > 0.5 * luma.amax(dim=(1, 2), keepdim=True)


def test_random_crops_keep_the_area_asked_for():
    from uniact_adapt.training.augment import augment_views

    views = torch.zeros(16, 1, 3, 64, 64, dtype=torch.uint8)
    views[..., 28:36, 28:36] = 255  # an 8×8 square in the middle
    generator = torch.Generator().manual_seed(0)
    whole = _bright_pixels(augment_views(views, generator, crop_area=(1.0, 1.0), crop_aspect=(1.0, 1.0)))
    assert torch.equal(whole, _bright_pixels(views.float()))  # a whole-image crop only jitters colours
    quarter = _bright_pixels(augment_views(views, generator, crop_area=(0.25, 0.25), crop_aspect=(1.0, 1.0)))
    inside = [mask for mask in quarter if not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())]
    assert len(inside) >= 4
    for mask in inside:  # half the width and height: a square the crop holds whole doubles in side
        assert 3.5 * 64 < mask.sum() < 4.5 * 64
    assert len({tuple(mask.nonzero()[0].tolist()) for mask in quarter}) > 8  # each image gets its own crop


def test_positions_after_crop_follow_what_the_crop_did_to_the_image():
    from uniact_adapt.training.augment import augment_views_and_crops, positions_after_crop

    size = 64
    views = torch.zeros(12, 1, 3, size, size, dtype=torch.uint8)
    views[..., 40:44, 18:22] = 255  # a 4×4 square centred at column 20, row 42

    def normalized(pixel: float) -> float:  # pixel-centre coordinate → -1..1 across the image
        return (pixel + 0.5) / size * 2 - 1

    augmented, crops = augment_views_and_crops(views, torch.Generator().manual_seed(0), crop_area=(0.5, 0.9))
    expected = positions_after_crop(torch.tensor([[[normalized(19.5), normalized(41.5)]]]).expand(12, 1, 2), crops)[:, 0]
    found = 0
    for mask, (x, y) in zip(_bright_pixels(augmented), expected.tolist()):
        if max(abs(x), abs(y)) > 0.8:
            continue  # near an edge, partly cropped away
        rows, cols = mask.nonzero(as_tuple=True)
        assert normalized(cols.float().mean().item()) == pytest.approx(x, abs=0.04)
        assert normalized(rows.float().mean().item()) == pytest.approx(y, abs=0.04)
        found += 1
    assert found >= 6


def test_crop_ranges_are_checked():
    with pytest.raises(ValueError, match="crop_area"):
        TrainConfig(crop_area=(0.9, 0.5))
    with pytest.raises(ValueError, match="crop_area"):
        TrainConfig(crop_area=(0.5, 1.2))
    with pytest.raises(ValueError, match="crop_aspect"):
        TrainConfig(crop_aspect=(0.0, 1.0))
    assert TrainConfig(crop_area=(0.8, 1.0), crop_aspect=(1.0, 1.0)).crop_area == (0.8, 1.0)


def test_proprio_noise_is_given_in_raw_units():
    from uniact_adapt.data.normalization import fit_normalization, normalized_proprio_noise

    rng = np.random.default_rng(0)
    proprio = np.stack([rng.normal(0, 0.5, 1000), rng.normal(0, 0.02, 1000)], axis=1)  # a wide and a narrow joint
    with_proprio, _ = fit_normalization("mean_std", proprio, [], proprio=proprio)
    noise = normalized_proprio_noise(0.05, with_proprio)
    scale = torch.tensor(with_proprio.proprio["scale"], dtype=torch.float32)
    torch.testing.assert_close(noise * scale, torch.full((2,), 0.05))  # 0.05 rad on every joint, however wide
    assert noise[1] > 10 * noise[0]
    assert normalized_proprio_noise(0.0, with_proprio) is None
    without_proprio, _ = fit_normalization("mean_std", proprio, [])
    assert normalized_proprio_noise(0.05, without_proprio) is None
