"""Pretraining uniact-mini: recipe checks, frame stores, per-domain heads and normalization, domain
sampling, temperature, exact resume, codebook metrics, the model card and shipping."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from conftest import TWO_CPU_PROCESSES, load_script, write_demo_dataset
from safetensors.torch import load_file
from typer.testing import CliRunner

from uniact_adapt.collect import CollectReport
from uniact_adapt.data.reading import LocalDataset
from uniact_adapt.errors import ConfigError, UniactError
from uniact_adapt.extractors.mini import MiniConfig, resize_to_input
from uniact_adapt.extractors.registry import EMBEDDED_CARD, load_embedded, load_extractor
from uniact_adapt.heads.checkpoint import list_heads, load_head
from uniact_adapt.pretraining import refinement
from uniact_adapt.pretraining import trainer as pretrain_trainer
from uniact_adapt.pretraining.card import MAX_SHIPPED_BYTES, codebook_usage, ship
from uniact_adapt.pretraining.config import PretrainConfig, load_pretrain_config
from uniact_adapt.pretraining.frames import open_frame_store, read_dataset, read_frame_vectors
from uniact_adapt.pretraining.trainer import choose_domain, pretrain
from uniact_adapt.training.demos import split_episodes

REPO = Path(__file__).resolve().parents[1]
JOINT_NAMES = [f"joint{i}" for i in range(1, 7)] + ["gripper"]
EEF_NAMES = ["x", "y", "z", "r11", "r21", "r31", "r12", "r22", "r32", "gripper"]
SMALL = {
    "steps": 12,
    "batch_size": 8,
    "log_every": 2,
    "validate_every": 4,
    "checkpoint_every": 4,
    "held_out_fraction": 0.34,
    "model": {"image_size": 32},
}


@pytest.fixture(scope="session")
def datasets(tmp_path_factory) -> Path:
    """Two domains with different action sizes; the second holds two datasets (two tasks), the
    second of which names cubes by colour, as `lift` does (its random images give the cubes colours)."""
    root = tmp_path_factory.mktemp("pretrain-data")
    write_demo_dataset(root / "panda_abs_joint", JOINT_NAMES, cameras=("primary",), episodes=3, frames=10, size=32, objects=2)
    (root / "panda_abs_joint" / "meta" / "uniact.json").write_text(
        json.dumps({"robot": {"name": "panda"}, "interface": "abs_joint", "task": "lift"})
    )
    for seed, task in [(1, "push"), (2, "lift")]:
        colour_words = {"instructions": ("lift the red cube", "lift the blue cube")} if task == "lift" else {}
        write_demo_dataset(
            root / "z1_abs_eef" / task,
            EEF_NAMES,
            cameras=("primary",),
            episodes=3,
            frames=10,
            size=32,
            seed=seed,
            action_fn=lambda episode, t, action: action * (1 + episode),
            objects=1 + seed,
            **colour_words,
        )
    (root / "z1_abs_eef" / "lift" / "meta" / "uniact.json").write_text(
        json.dumps({"robot": {"name": "z1"}, "interface": "abs_eef", "task": "lift", "variant": "hard"})
    )
    return root


def write_recipe(folder: Path, datasets: Path, **overrides) -> Path:
    recipe = {
        "out": "run",
        "frame_dir": "frames",
        "domains": [
            {"name": "panda_abs_joint", "arm": "panda", "interface": "abs_joint", "datasets": [str(datasets / "panda_abs_joint")]},
            {
                "name": "z1_abs_eef",
                "arm": "z1",
                "interface": "abs_eef",
                "weight": 2.0,
                "datasets": [str(datasets / "z1_abs_eef" / "push"), str(datasets / "z1_abs_eef" / "lift")],
            },
        ],
        **SMALL,
        **overrides,
    }
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "recipe.yaml"
    path.write_text(yaml.safe_dump(recipe))
    return path


def run(recipe: Path, **kwargs):
    return pretrain(load_pretrain_config(recipe), recipe, progress=False, **kwargs)


@pytest.fixture(scope="module")
def finished(datasets, tmp_path_factory):
    """One finished short run: (recipe path, result)."""
    recipe = write_recipe(tmp_path_factory.mktemp("finished"), datasets)
    return recipe, run(recipe)


def test_recipe_errors_name_the_file_and_the_field(datasets, tmp_path):
    def error_of(**overrides) -> str:
        path = write_recipe(tmp_path, datasets, **overrides)
        with pytest.raises(ConfigError) as caught:
            load_pretrain_config(path)
        return str(caught.value)

    base = yaml.safe_load(write_recipe(tmp_path, datasets).read_text())
    negative = [base["domains"][0], {**base["domains"][1], "weight": -1}]
    assert error_of(domains=negative).startswith(f"{tmp_path / 'recipe.yaml'}: domains[1].weight: -1 is not allowed")
    assert "domains[0].interface: 'velocity' is not allowed: allowed: abs_joint" in error_of(
        domains=[{**base["domains"][0], "interface": "velocity"}]
    )
    assert "domains: [" in error_of(domains=[base["domains"][0]] * 2) and "used twice" in error_of(domains=[base["domains"][0]] * 2)
    assert "recipe.yaml: model: " in (message := error_of(model={"trunk_channels": [12, 32, 64, 128, 256]})) and "multiple of 8" in message
    assert "lr_schedule: unknown field" in error_of(lr_schedule="cosine")
    assert "set goal_loss_weight > 0 too" in error_of(goal_counterfactual_share=0.5)
    assert "set goal_counterfactual_share > 0 too" in error_of(goal_loss_weight=1.0, goal_warmup_steps=10)
    assert "goal_counterfactual_share: 1.5 is not allowed" in error_of(goal_loss_weight=1.0, goal_counterfactual_share=1.5)
    unlisted = {**base["domains"][1], "fixed_datasets": {"lift_more": {"task": "lift", "episodes": 3, "seed": 9000}}}
    assert "domains[0].fixed_datasets: " in (message := error_of(domains=[unlisted]))
    assert "'lift_more' is not the folder name of one of the domain's datasets (lift, push)" in message
    no_episodes = {**base["domains"][1], "fixed_datasets": {"lift": {"task": "lift", "episodes": 0, "seed": 9000}}}
    assert "domains[0].fixed_datasets.lift.episodes: 0 is not allowed" in error_of(domains=[no_episodes])

    missing = write_recipe(tmp_path / "missing", datasets, domains=[{**base["domains"][1], "datasets": ["nowhere"]}])
    with pytest.raises(ConfigError, match=r"recipe.yaml: domains\[0\].datasets\[0\]: .*nowhere: not a LeRobot v3 dataset"):
        run(missing)
    wrong_arm = write_recipe(tmp_path / "arm", datasets, domains=[{**base["domains"][0], "arm": "z1"}])
    with pytest.raises(ConfigError, match=r"domains\[0\].datasets\[0\]: .* recorded with arm 'panda', the domain says 'z1'"):
        run(wrong_arm)


def test_the_shipped_recipe_holds_out_airbot_and_mixes_interfaces():
    recipe = load_pretrain_config(REPO / "configs" / "pretrain" / "uniact-mini.yaml")
    arms = {d.arm for d in recipe.domains}
    assert len(arms) >= 5 and not any(arm.startswith("airbot") for arm in arms)
    assert {d.interface for d in recipe.domains} == {"abs_joint", "rel_joint", "abs_eef", "rel_eef"}
    assert all(path.is_relative_to(REPO / "runs" / "pretrain-data") for d in recipe.domains for path in d.datasets)
    assert recipe.model == MiniConfig()  # the recipe trains the architecture the package loads by default
    assert (recipe.temperature_start, recipe.temperature_end) == (2.0, 0.5)


def test_the_shipped_weights_were_trained_by_the_shipped_recipe():
    # Paths aside (the card keeps them as the run's recipe wrote them), rerunning the recipe is
    # rerunning what made the embedded weights.
    def training_fields(config: dict) -> dict:
        domains = [
            {key: value for key, value in domain.items() if key not in ("datasets", "fixed_datasets")} for domain in config["domains"]
        ]
        return {**{key: value for key, value in config.items() if key not in ("out", "frame_dir")}, "domains": domains}

    # Read as a recipe, so that a field added since takes its default (which keeps what it adds off).
    shipped_card = PretrainConfig.model_validate(json.loads(EMBEDDED_CARD.read_text())["card"]["config"], context={"base": REPO})
    recipe = load_pretrain_config(REPO / "configs" / "pretrain" / "uniact-mini.yaml")
    assert training_fields(shipped_card.model_dump(mode="json")) == training_fields(recipe.model_dump(mode="json"))


@pytest.mark.parametrize("recipe", sorted((REPO / "configs" / "pretrain").rglob("*.yaml")), ids=lambda path: path.name)
def test_every_committed_recipe_loads_and_reads_the_shipped_recipes_data(recipe):
    config = load_pretrain_config(recipe)
    shipped = load_pretrain_config(REPO / "configs" / "pretrain" / "uniact-mini.yaml")
    assert [d.name for d in config.domains] == [d.name for d in shipped.domains]
    for domain, shipped_domain in zip(config.domains, shipped.domains):
        # tools/make_pretrain_data.py, run on the shipped recipe, writes everything any recipe reads,
        # but for a recipe whose backbone reads more cameras: the same datasets recorded with them
        # (the tool's --like), in a data folder of the same layout; and but for a recipe's own
        # fixed datasets, which the tool adds when run on that recipe.
        if domain.extra_camera_keys:
            layout = {(path.parent.name, path.name) for path in shipped_domain.datasets}
            own = {(path.parent.name, path.name) for path in domain.datasets if path.name in domain.fixed_datasets}
            assert {(path.parent.name, path.name) for path in domain.datasets} <= layout | own
            assert not set(domain.datasets) & set(shipped_domain.datasets)
        else:
            added = set(domain.datasets) - set(shipped_domain.datasets)
            assert {path.name for path in added} <= set(domain.fixed_datasets) - set(shipped_domain.fixed_datasets)
            assert {path.parent for path in added} <= {path.parent for path in shipped_domain.datasets}
    assert config.frame_dir == shipped.frame_dir
    assert (config.out == shipped.out) == (recipe == REPO / "configs" / "pretrain" / "uniact-mini.yaml")  # experiments keep their own runs


def test_the_data_tool_splits_the_frames_over_the_task_datasets_and_adds_the_fixed_ones(tmp_path, monkeypatch):
    tool = load_script(REPO / "tools" / "make_pretrain_data.py", monkeypatch)
    # Costs as if measured: 50-step expert episodes, 10 ms a frame, on every arm and task.
    monkeypatch.setattr(tool, "expert_steps", lambda arm, task, variant, workspace: 50.0)
    monkeypatch.setattr(tool, "rendered_seconds_per_step", lambda workspace, task, variant, cameras: 0.01 - tool.WRITE_SECONDS_PER_FRAME)
    data = tmp_path / "data"
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(
        yaml.safe_dump(
            {
                "out": "run",
                "frame_dir": "frames",
                "domains": [
                    {
                        "name": "panda_abs_joint",
                        "arm": "panda",
                        "interface": "abs_joint",
                        "datasets": [str(data / "panda_abs_joint" / name) for name in ("lift", "lift_more", "push")],
                        "fixed_datasets": {"lift_more": {"task": "lift", "episodes": 30, "seed": 9000}},
                    },
                    {"name": "z1_abs_eef", "arm": "z1", "interface": "abs_eef", "datasets": [str(data / "z1_abs_eef" / "push")]},
                ],
            }
        )
    )

    def planned(scale=1.0, budget=1e9, like=None):
        datasets, _, alpha = tool.plan(recipe, None, round(3000 * scale), "easy", tmp_path / "workspaces", budget, scale, like)
        return {f"{d.domain}/{d.out.name}": (d.task, d.episodes, d.seed) for d in datasets}, alpha

    # 1000 frames (20 episodes) for each task dataset, seeds in the split's order; the fixed one as written.
    assert planned() == (
        {
            "panda_abs_joint/lift": ("lift", 20, 0),
            "panda_abs_joint/lift_more": ("lift", 30, 9000),
            "panda_abs_joint/push": ("push", 20, 2000),
            "z1_abs_eef/push": ("push", 20, 4000),
        },
        0.0,
    )
    assert planned(scale=0.1)[0]["panda_abs_joint/lift_more"] == ("lift", 3, 9000)
    # The fixed dataset's 15 s lie outside the split's budget: 30 s of even split still fit 32 s,
    # 29 s no longer.
    assert planned(budget=32.0)[1] == 0.0 and planned(budget=29.0)[1] > 0
    # --like: every dataset gets the episodes its namesake there holds, at the same seeds.
    like = tmp_path / "before"
    for name, episodes in [
        ("panda_abs_joint/lift", 7),
        ("panda_abs_joint/lift_more", 5),
        ("panda_abs_joint/push", 6),
        ("z1_abs_eef/push", 4),
    ]:
        (like / name / "meta").mkdir(parents=True)
        (like / name / "meta" / "info.json").write_text(json.dumps({"total_episodes": episodes}))
    assert planned(like=like) == (
        {
            "panda_abs_joint/lift": ("lift", 7, 0),
            "panda_abs_joint/lift_more": ("lift", 5, 9000),
            "panda_abs_joint/push": ("push", 6, 2000),
            "z1_abs_eef/push": ("push", 4, 4000),
        },
        None,
    )
    with pytest.raises(SystemExit, match=r"--like: .*nowhere/panda_abs_joint/lift is not a dataset"):
        planned(like=tmp_path / "nowhere")

    # Each dataset records the cameras its domain's backbone reads.
    def cameras():
        return {d.cameras for d in tool.plan(recipe, None, 3000, "easy", tmp_path / "workspaces", 1e9)[0]}

    assert cameras() == {("primary",)}
    recipe.write_text(yaml.safe_dump({**yaml.safe_load(recipe.read_text()), "extra_camera_keys": ["observation.images.wrist"]}))
    assert cameras() == {("primary", "wrist")}
    recipe.write_text(recipe.read_text().replace("seed: 9000", "seed: 4000"))
    with pytest.raises(SystemExit, match="lift_more: seed 4000 falls in the split datasets' seed ranges; use a seed >= 6000"):
        planned()


def test_a_fixed_dataset_may_move_the_cameras_less_than_the_data_tools_scenes(tmp_path, monkeypatch):
    tool = load_script(REPO / "tools" / "make_pretrain_data.py", monkeypatch)
    monkeypatch.setattr(tool, "expert_steps", lambda arm, task, variant, workspace: 50.0)
    monkeypatch.setattr(tool, "rendered_seconds_per_step", lambda workspace, task, variant, cameras: 0.01)
    data = tmp_path / "data" / "panda_abs_joint"
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(
        yaml.safe_dump(
            {
                "out": "run",
                "frame_dir": "frames",
                "domains": [
                    {
                        "name": "panda_abs_joint",
                        "arm": "panda",
                        "interface": "abs_joint",
                        "datasets": [str(data / name) for name in ("lift", "lift_more", "lift_demos")],
                        "fixed_datasets": {
                            "lift_more": {"task": "lift", "episodes": 3, "seed": 9000},
                            "lift_demos": {"task": "lift", "episodes": 3, "seed": 9000, "camera_jitter": 0.01},
                        },
                    }
                ],
            }
        )
    )
    datasets, _, _ = tool.plan(recipe, None, 300, "easy", tmp_path / "workspaces", 1e9)
    jitter = {d.out.name: d.camera_jitter for d in datasets}
    assert jitter == {"lift": tool.SCENE.camera_jitter, "lift_more": tool.SCENE.camera_jitter, "lift_demos": 0.01}
    assert tool.SCENE.camera_jitter == 0.03
    # The collection records its scenes with that jitter and the data tool's other randomization.
    scenes = []
    monkeypatch.setattr(
        tool, "collect", lambda workspace, out, config, **_: scenes.append(config.scene) or CollectReport(out, 3, 3, 3, 0, 0.0, None)
    )
    monkeypatch.setattr(tool, "load_workspace", lambda workspace: None)
    monkeypatch.setattr(tool, "total_frames", lambda root: 0)
    tool.collect_dataset(datasets[-1], tmp_path / "workspaces" / "panda_abs_joint", "easy")
    assert scenes == [tool.SCENE.model_copy(update={"camera_jitter": 0.01})] and scenes[0].randomize_table_colour


def test_the_data_tool_keeps_the_split_its_first_run_planned_when_the_costs_come_out_otherwise(tmp_path, monkeypatch):
    tool = load_script(REPO / "tools" / "make_pretrain_data.py", monkeypatch)
    # 50-step expert episodes; each domain's cost per frame as measured now (the workspace folder is the domain's name).
    cost = {"panda_abs_joint": 0.01, "z1_abs_eef": 0.01}
    monkeypatch.setattr(tool, "expert_steps", lambda arm, task, variant, workspace: 50.0)
    monkeypatch.setattr(
        tool,
        "rendered_seconds_per_step",
        lambda workspace, task, variant, cameras: cost[Path(workspace).name] - tool.WRITE_SECONDS_PER_FRAME,
    )
    data = tmp_path / "data"
    recipe = tmp_path / "recipe.yaml"
    domains = [
        {
            "name": "panda_abs_joint",
            "arm": "panda",
            "interface": "abs_joint",
            "datasets": [str(data / "panda_abs_joint" / name) for name in ("lift", "lift_more")],
            "fixed_datasets": {"lift_more": {"task": "lift", "episodes": 30, "seed": 9000}},
        },
        {"name": "z1_abs_eef", "arm": "z1", "interface": "abs_eef", "datasets": [str(data / "z1_abs_eef" / "push")]},
    ]
    recipe.write_text(yaml.safe_dump({"out": "run", "frame_dir": "frames", "domains": domains}))

    def planned() -> tuple[dict, int]:
        # 2000 frames within 30 single-process seconds: an even split at 10 ms a frame (20 s).
        datasets, _, _ = tool.plan(recipe, None, 2000, "easy", tmp_path / "workspaces", 30.0)
        datasets, kept = tool.keep_saved_plan(datasets, data)
        tool.save_plan(datasets, data)
        return {f"{d.domain}/{d.out.name}": (d.episodes, d.seed) for d in datasets}, kept

    first = {"panda_abs_joint/lift": (20, 0), "panda_abs_joint/lift_more": (30, 9000), "z1_abs_eef/push": (20, 2000)}
    assert planned() == (first, 0)
    assert json.loads((data / tool.PLAN_FILE).read_text())["datasets"]["panda_abs_joint/lift"] == {
        "task": "lift",
        "seed": 0,
        "episodes": 20,
    }
    # Panda measured 4x dearer: a fresh plan would give it fewer frames; the saved plan stands.
    cost["panda_abs_joint"] = 0.04
    fresh, _, alpha = tool.plan(recipe, None, 2000, "easy", tmp_path / "workspaces", 30.0)
    assert alpha > 0 and fresh[0].episodes < 20
    assert planned() == (first, 2)
    # A fixed dataset follows the recipe; a dataset whose seed moved (one inserted before it) is planned afresh.
    domains[0]["fixed_datasets"]["lift_more"]["episodes"] = 40
    domains[0]["datasets"].insert(0, str(data / "panda_abs_joint" / "push"))
    recipe.write_text(yaml.safe_dump({"out": "run", "frame_dir": "frames", "domains": domains}))
    now, kept = planned()
    assert now["panda_abs_joint/lift_more"] == (40, 9000) and kept == 0
    assert now["panda_abs_joint/lift"][1] == 2000 and now["panda_abs_joint/lift"][0] != 20


def test_a_recipe_starts_from_its_base_whose_paths_stay_relative_to_the_base(tmp_path):
    base = tmp_path / "shipped" / "recipe.yaml"
    base.parent.mkdir()
    base.write_text(
        yaml.safe_dump(
            {
                "out": "run",
                "frame_dir": "frames",
                "steps": 7,
                "lr": 1e-3,
                "domains": [
                    {"name": "a", "arm": "panda", "interface": "abs_joint", "datasets": ["data/a"]},
                    {"name": "b", "arm": "z1", "interface": "abs_eef", "datasets": ["data/b"], "chunk_length": 2},
                ],
            }
        )
    )
    experiment = tmp_path / "experiments" / "more" / "recipe.yaml"
    experiment.parent.mkdir(parents=True)
    experiment.write_text(yaml.safe_dump({"base": "../../shipped/recipe.yaml", "out": "run", "steps": 3, "chunk_length": 8}))
    config = load_pretrain_config(experiment)
    assert (config.steps, config.lr) == (3, 1e-3)
    assert [d.datasets for d in config.domains] == [[tmp_path / "shipped" / "data" / "a"], [tmp_path / "shipped" / "data" / "b"]]
    assert (config.out, config.frame_dir) == (experiment.parent / "run", tmp_path / "shipped" / "frames")
    assert [d.chunk_length for d in config.domains] == [8, 2]  # the recipe's chunk unless a domain sets its own
    assert [d.chunk_length for d in load_pretrain_config(base).domains] == [4, 2]
    base.write_text(yaml.safe_dump({"base": "../experiments/more/recipe.yaml"}))
    with pytest.raises(ConfigError, match=r"base: .* inherits from this recipe again"):
        load_pretrain_config(experiment)


def test_frame_store_holds_resized_frames_and_resumes_an_interrupted_build(datasets, tmp_path, monkeypatch):
    source = datasets / "z1_abs_eef" / "push"
    decoded = []
    original = LocalDataset.episode_images

    def counting(self, frames, key):
        decoded.append(int(self.episode_index[frames[0]]))
        if len(decoded) == 2 and fail:
            raise KeyboardInterrupt  # killed while decoding the second episode
        return original(self, frames, key)

    monkeypatch.setattr(LocalDataset, "episode_images", counting)
    fail = True
    with pytest.raises(KeyboardInterrupt):
        open_frame_store(source, tmp_path, 24, "observation.images.primary", "action", progress=False)
    assert [p.suffix for p in tmp_path.iterdir()] == [".partial"]
    fail, decoded[:] = False, []
    store = open_frame_store(source, tmp_path, 24, "observation.images.primary", "action", progress=False)
    assert decoded == [1, 2]  # the first episode was kept, not decoded again
    assert open_frame_store(source, tmp_path, 24, "observation.images.primary", "action", progress=False).folder == store.folder
    assert decoded == [1, 2]  # a complete store is only opened

    dataset, names = read_dataset(source, "observation.images.primary", "action")
    expected = (resize_to_input(original(dataset, dataset.episodes[1], "observation.images.primary"), 24) * 255).round().to(torch.uint8)
    assert store.frames.shape == (30, 3, 24, 24) and names == EEF_NAMES == store.action_names
    torch.testing.assert_close(torch.from_numpy(np.asarray(store.frames[10:20])), expected, rtol=0, atol=0)
    np.testing.assert_allclose(store.actions, dataset.vectors["action"])
    assert store.instructions == ["stack the small cube on the cuboid", "pick up the cube"]
    assert open_frame_store(source, tmp_path, 32, "observation.images.primary", "action", progress=False).folder != store.folder


def test_each_domain_has_its_own_head_and_normalization(finished, datasets):
    recipe, result = finished
    config = load_pretrain_config(recipe)
    out = config.out
    for domain, names, sources in [
        ("panda_abs_joint", JOINT_NAMES, [datasets / "panda_abs_joint"]),
        ("z1_abs_eef", EEF_NAMES, [datasets / "z1_abs_eef" / "push", datasets / "z1_abs_eef" / "lift"]),
    ]:
        loaded = load_head(out / "heads", domain)
        head, metadata = loaded.head, loaded.metadata
        assert metadata.action_names == names and head.action_dim == len(names)
        assert metadata.robot == domain.split("_")[0] and metadata.interface == domain.split("_", 1)[1]
        # Fitted on this domain's training episodes only (numbered across its datasets).
        read = [read_dataset(s, "observation.images.primary", "action")[0] for s in sources]
        all_actions = np.concatenate([r.vectors["action"] for r in read])
        episode = np.concatenate([r.episode_index + 3 * i for i, r in enumerate(read)])
        train_episodes, _ = split_episodes(3 * len(sources), config.held_out_fraction, config.seed)
        mean = all_actions[np.isin(episode, train_episodes)].mean(0)
        np.testing.assert_allclose(metadata.normalization.action["offset"][:-1], mean[:-1], rtol=1e-6)
        assert metadata.normalization.action["offset"][-1] == 0.5  # grippers map [0, 1] to [-1, 1]
    card = json.loads((out / "card.json").read_text())
    assert card["data_mix"]["frames"] == 90 and card["data_mix"]["episodes"] == 9
    assert card["data_mix"]["arms"] == ["panda", "z1"] and card["data_mix"]["tasks"] == ["lift"]
    z1 = card["data_mix"]["domains"][1]
    assert z1["sampling_probability"] == pytest.approx(2 / 3) and len(z1["datasets"]) == 2 and z1["held_out_episodes"] == 2
    assert set(card["loss"]) == {"panda_abs_joint", "z1_abs_eef"} and all(v["validation"] > 0 for v in card["loss"].values())
    assert card["training"]["steps"] == 12 and result.steps == 12 and card["training"]["wall_seconds"] > 0
    assert (card["config"]["out"], card["config"]["frame_dir"]) == ("run", "frames")  # no machine-specific paths in a card
    header = (out / "curves.csv").read_text().splitlines()[0].split(",")
    assert {"train_loss/z1_abs_eef", "validation_loss/panda_abs_joint", "temperature", "batch_codes_used"} <= set(header)
    assert (out / "curves.png").read_bytes()[:4] == (out / "domain_curves.png").read_bytes()[:4] == b"\x89PNG"
    assert "| z1_abs_eef | z1 | abs_eef | 0.667 | 60 | 6 (2) |" in (out / "card.md").read_text()


def test_codebook_numbers_in_the_card_are_the_held_out_hard_codes(finished):
    recipe, result = finished
    card = json.loads((load_pretrain_config(recipe).out / "card.json").read_text())
    codebook = card["codebook"]
    assert codebook["frames"] == 30 and sum(d["frames"] for d in codebook["per_domain"].values()) == 30
    assert result.codes_used == codebook["codes_used"] <= 30 and 1.0 <= result.perplexity <= codebook["codes_used"]


def test_domains_are_drawn_by_weight_and_alike_from_equal_seeds():
    probabilities = torch.tensor([0.2, 0.3, 0.5], dtype=torch.float64)
    draws = [choose_domain(probabilities, torch.Generator().manual_seed(7)) for _ in range(3)]
    assert len(set(draws)) == 1  # every process, seeded alike, trains the same domain
    generator = torch.Generator().manual_seed(0)
    counts = np.bincount([choose_domain(probabilities, generator) for _ in range(4000)], minlength=3)
    np.testing.assert_allclose(counts / 4000, [0.2, 0.3, 0.5], atol=0.03)


def test_temperature_decays_linearly_from_start_to_end(finished):
    recipe, _ = finished
    rows = (load_pretrain_config(recipe).out / "curves.csv").read_text().splitlines()
    header = rows[0].split(",")
    step, temperature = header.index("step"), header.index("temperature")
    points = [(int(r.split(",")[step]), float(r.split(",")[temperature])) for r in rows[1:]]
    # The temperature of a row is the one its last step trained at: 2.0 at step 1, 0.5 after all 12 steps.
    assert points == [(s, pytest.approx(2.0 - 1.5 * (s - 1) / 12)) for s in range(2, 13, 2)]


@pytest.mark.parametrize(
    "proprio",
    [
        {},
        {"use_proprio": True, "proprio_noise": 0.05},
        {"object_loss_weight": 1.0},
        {"goal_loss_weight": 1.0},
        {"goal_loss_weight": 1.0, "goal_counterfactual_share": 0.5},
        # killed at step 4, inside the warm-up
        {"goal_loss_weight": 1.0, "goal_counterfactual_share": 0.5, "goal_warmup_steps": 5},
    ],
    ids=["paper", "proprio", "object_positions", "goal_position", "counterfactual_goals", "goal_warmup"],
)
def test_resume_continues_exactly(datasets, tmp_path, monkeypatch, request, proprio):
    if proprio.get("goal_counterfactual_share"):
        # With counterfactuals, two identical runs at two threads differ in the 7th digit (measured;
        # why is not known, the other settings are exact at two); at one thread they are equal.
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        request.addfinalizer(lambda: torch.set_num_threads(threads))
    straight = write_recipe(tmp_path / "straight", datasets, steps=8, **proprio)
    run(straight)
    split = write_recipe(tmp_path / "split", datasets, steps=8, **proprio)
    original = pretrain_trainer.save_state

    def killed_after_step_4(folder, step, *args, **kwargs):
        original(folder, step, *args, **kwargs)
        if step == 4:
            raise KeyboardInterrupt

    monkeypatch.setattr(pretrain_trainer, "save_state", killed_after_step_4)
    with pytest.raises(KeyboardInterrupt):
        run(split)
    monkeypatch.undo()
    with pytest.raises(UniactError, match="already holds a pretraining run; pass --resume"):
        run(split)
    run(split, resume=True)
    for name in ["extractor.safetensors", "heads/panda_abs_joint.safetensors", "heads/z1_abs_eef.safetensors"]:
        expected, resumed = load_file(tmp_path / "straight" / "run" / name), load_file(tmp_path / "split" / "run" / name)
        for key, value in expected.items():
            torch.testing.assert_close(resumed[key], value, rtol=0, atol=0)
    assert (tmp_path / "split" / "run" / "curves.csv").read_text() == (tmp_path / "straight" / "run" / "curves.csv").read_text()

    toggled = [
        {"use_proprio": not proprio.get("use_proprio", False)},
        {"object_loss_weight": 0.0 if proprio.get("object_loss_weight") else 1.0},
        {"goal_loss_weight": 0.0 if proprio.get("goal_loss_weight") else 1.0, "goal_counterfactual_share": 0.0},
        {"goal_loss_weight": 1.0, "goal_counterfactual_share": 0.0 if proprio.get("goal_counterfactual_share") else 0.5},
        {"goal_loss_weight": 1.0, "goal_counterfactual_share": 0.5, "goal_warmup_steps": 0 if proprio.get("goal_warmup_steps") else 2},
    ]
    for change in [{"lr": 1e-3}, {"model": {"image_size": 32, "feature_dim": 128}}, *toggled]:
        settings = {**proprio, **change}
        if not settings.get("goal_counterfactual_share"):
            settings.pop("goal_warmup_steps", None)  # the warm-up needs counterfactuals
        changed = write_recipe(tmp_path / "split", datasets, steps=8, **settings)
        with pytest.raises(UniactError, match="used other settings or data"):
            run(changed, resume=True)


def test_a_backbone_that_reads_the_wrist_camera_pretrains_on_both_views(datasets, tmp_path):
    data = tmp_path / "data" / "panda_abs_joint"
    write_demo_dataset(data, JOINT_NAMES, cameras=("primary", "wrist"), episodes=3, frames=10, size=32, objects=2)
    (data / "meta" / "uniact.json").write_text(json.dumps({"robot": {"name": "panda"}, "interface": "abs_joint", "task": "lift"}))
    domains = [{"name": "panda_abs_joint", "arm": "panda", "interface": "abs_joint", "datasets": [str(data)]}]
    recipe = write_recipe(
        tmp_path,
        datasets,
        steps=4,
        domains=domains,
        extra_camera_keys=["observation.images.wrist"],
        head={"vision_pooling": "view_mean"},
        object_loss_weight=1.0,
    )
    config = load_pretrain_config(recipe)
    domain = pretrain_trainer.prepare_domain(config, 0, recipe, progress=False)
    index = domain.train_frames[:5]
    wrist = open_frame_store(data, config.frame_dir, config.model.image_size, "observation.images.wrist", "action", progress=False)
    views = domain.frames.views(index)
    size = config.model.image_size
    assert views.shape == (5, 2, 3, size, size) and torch.equal(views[:, 0], domain.frames.images(index))
    assert torch.equal(views[:, 1], torch.from_numpy(wrist.frames[index])) and not torch.equal(views[:, 0], views[:, 1])
    run(recipe)
    loaded = load_head(config.out / "heads", "panda_abs_joint")
    assert loaded.metadata.head.backbone_cameras == ["primary", "wrist"] and loaded.metadata.inputs.num_views == 2
    tokens, u = torch.randn(2, 2, 9, 512), torch.randn(2, 128)
    with torch.no_grad():  # the head reads the second view: a new robot's wrist camera
        head = loaded.head.eval()
        changed = tokens.clone()
        changed[:, 1] += 1
        assert not torch.allclose(head(tokens, u, None).actions, head(changed, u, None).actions)

    # The wrist camera must be in every dataset; the error names the recipe's field.
    primary_only = write_recipe(tmp_path / "primary_only", datasets, extra_camera_keys=["observation.images.wrist"])
    with pytest.raises(ConfigError, match=r"domains\[0\].datasets\[0\]: .*no camera key 'observation.images.wrist'"):
        run(primary_only)
    for keys, wanted in [
        (["wrist"], "not a camera key: allowed are observation.images.<camera>"),
        (["observation.images.primary"], "listed twice"),
    ]:
        with pytest.raises(ConfigError, match=r"domains\[0\].extra_camera_keys: .*" + wanted):
            load_pretrain_config(write_recipe(tmp_path / "bad", datasets, extra_camera_keys=keys))


def test_proprio_heads_read_the_state_normalized_on_training_episodes(datasets, tmp_path):
    recipe = write_recipe(tmp_path, datasets, steps=4, use_proprio=True, proprio_noise=0.05, execution="ensemble")
    config = load_pretrain_config(recipe)
    run(recipe)
    loaded = load_head(config.out / "heads", "panda_abs_joint")
    assert loaded.metadata.inputs.proprio_dim == 7 and loaded.metadata.head.use_proprio
    assert loaded.metadata.head.default_execution == "ensemble"  # as the recipe says, not the MLP's replan
    state = read_frame_vectors(datasets / "panda_abs_joint", "observation.state")[0]
    episodes = read_dataset(datasets / "panda_abs_joint", "observation.images.primary", "action")[0].episode_index
    train_episodes, _ = split_episodes(3, config.held_out_fraction, config.seed)
    np.testing.assert_allclose(loaded.metadata.normalization.proprio["offset"], state[np.isin(episodes, train_episodes)].mean(0), rtol=1e-6)
    head = loaded.head.eval()
    tokens, u, proprio = torch.randn(2, 1, 4, 512), torch.randn(2, 128), torch.randn(2, 7)
    with torch.no_grad():
        assert not torch.allclose(head(tokens, u, proprio).actions, head(tokens, u, proprio + 1).actions)


def test_training_batches_get_the_recipes_crops(datasets, tmp_path, monkeypatch):
    crops = []
    original = pretrain_trainer.augment_views_and_crops

    def recording(views, generator, crop_area, crop_aspect):
        crops.append((crop_area, crop_aspect))
        return original(views, generator, crop_area, crop_aspect)

    monkeypatch.setattr(pretrain_trainer, "augment_views_and_crops", recording)
    run(write_recipe(tmp_path, datasets, steps=2, crop_area=[0.8, 1.0]))
    assert crops == [((0.8, 1.0), (3 / 4, 4 / 3))] * 2
    with pytest.raises(ConfigError, match=r"recipe.yaml: crop_area: .*not a range: 0 < low <= high <= 1"):
        load_pretrain_config(write_recipe(tmp_path / "bad", datasets, crop_area=[0.8, 1.2]))


@pytest.mark.parametrize(
    "field, setting",
    [("proprio_key", {"use_proprio": True}), ("pixels_key", {"object_loss_weight": 1.0}), ("pixels_key", {"goal_loss_weight": 1.0})],
)
def test_a_missing_input_is_refused_naming_the_field(datasets, tmp_path, field, setting):
    recipe = write_recipe(tmp_path, datasets, **setting)
    data = yaml.safe_load(recipe.read_text())
    data["domains"][0][field] = "observation.joints"
    recipe.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=rf"domains\[0\]\.{field}.*no key 'observation.joints'"):
        run(recipe)


def test_object_targets_keep_the_tcp_sort_objects_left_to_right_and_follow_the_crop():
    from uniact_adapt.pretraining.trainer import object_targets

    # One TCP slot, three object slots (the last empty), as (x, y, filled).
    pixels = torch.tensor([[[0.1, 0.2, 1], [0.5, -0.5, 1], [-0.4, 0.3, 1], [0.0, 0.0, 0]]])
    targets, mask = object_targets(pixels, tcp_slots=1, crops=None)
    torch.testing.assert_close(targets, torch.tensor([[[0.1, 0.2], [-0.4, 0.3], [0.5, -0.5], [0.0, 0.0]]]))
    assert mask.tolist() == [[True, True, True, False]]
    # The right half of the image, stretched: x' = 2x - 1, so the object at x = -0.4 leaves the
    # image and the one at 0.5 becomes the first in view.
    right_half = torch.tensor([[[0.5, 0.0, 0.5], [0.0, 1.0, 0.0]]])
    targets, mask = object_targets(pixels, tcp_slots=1, crops=right_half)
    torch.testing.assert_close(targets[0, :2], torch.tensor([[-0.8, 0.2], [0.0, -0.5]]))
    assert mask.tolist() == [[True, True, False, False]]


def curve_of_a_short_run(folder: Path, datasets: Path, column: str, **setting) -> list[float]:
    """One column of curves.csv of a 4-step run of the recipe with `setting`."""
    recipe = write_recipe(folder, datasets, steps=4, **setting)
    run(recipe)
    with open(load_pretrain_config(recipe).out / "curves.csv") as rows:
        return [float(row[column]) for row in csv.DictReader(rows)]


def test_the_object_position_term_trains_only_when_the_recipe_asks(datasets, tmp_path):
    assert all(loss > 0 for loss in curve_of_a_short_run(tmp_path / "on", datasets, "object_loss", object_loss_weight=1.0))
    assert curve_of_a_short_run(tmp_path / "off", datasets, "object_loss") == [0.0, 0.0]
    card = json.loads((tmp_path / "on" / "run" / "card.json").read_text())
    errors = card["object_positions"]["held_out_error_px"]  # of the 32-pixel images, positions up to 0.8 of the half-width
    assert card["object_positions"]["weight"] == 1.0 and 0 < errors["tcp"] < 32 and 0 < errors["objects"] < 32
    assert "px (TCP)" in (tmp_path / "on" / "run" / "card.md").read_text()
    assert "object_positions" not in json.loads((tmp_path / "off" / "run" / "card.json").read_text())
    assert "Object positions" not in (tmp_path / "off" / "run" / "card.md").read_text()


def test_codebook_usage_counts_distinct_codes_and_perplexity():
    assert codebook_usage(np.array([0, 0, 1, 1])).to_json() == {"frames": 4, "codes_used": 2, "perplexity": pytest.approx(2.0)}
    even = codebook_usage(np.repeat(np.arange(64), 3))
    assert (even.codes_used, even.perplexity) == (64, pytest.approx(64.0))
    assert (codebook_usage(np.full(10, 17)).codes_used, codebook_usage(np.full(10, 17)).perplexity) == (1, pytest.approx(1.0))
    skewed = codebook_usage(np.array([5, 5, 5, 9]))
    assert skewed.perplexity == pytest.approx(math.exp(-(0.75 * math.log(0.75) + 0.25 * math.log(0.25))))


def test_a_finished_run_loads_as_uniact_mini_without_shipping(finished, tmp_path):
    recipe, _ = finished
    out = load_pretrain_config(recipe).out
    loaded = load_extractor("uniact-mini", checkpoint=out)
    saved = load_file(out / "extractor.safetensors")
    assert loaded.config.image_size == 32 and loaded.state_dict().keys() == saved.keys()
    for key, value in loaded.state_dict().items():
        torch.testing.assert_close(value, saved[key], rtol=0, atol=0)
    assert loaded.identity() == load_extractor("uniact-mini", checkpoint=out / "extractor.safetensors").identity()
    with pytest.raises(UniactError, match="not a finished pretraining run"):
        load_extractor("uniact-mini", checkpoint=tmp_path)


def test_ship_writes_weights_the_loader_verifies(finished, tmp_path):
    recipe, result = finished
    out = load_pretrain_config(recipe).out
    report = ship(out, tmp_path)
    weights, card = tmp_path / "uniact-mini.safetensors", tmp_path / "uniact-mini.json"
    assert report.weights == str(weights) and weights.stat().st_size <= MAX_SHIPPED_BYTES
    model = load_embedded(weights, card)
    assert model.config == MiniConfig(image_size=32)
    assert not any(key.startswith("heads.") for key in load_file(weights))
    # Every pretraining head ships beside the weights, and names exactly them, so it runs on the shipped extractor.
    assert report.heads == list_heads(out / "heads") and "z1_abs_eef" in report.heads
    assert list_heads(tmp_path / "heads") == report.heads and sorted(p.name for p in (tmp_path / "heads").iterdir()) == sorted(
        p.name for p in (out / "heads").iterdir()
    )
    assert load_head(tmp_path / "heads", "z1_abs_eef").metadata.extractor == model.identity()
    assert (tmp_path / "heads").stat().st_mode & 0o777 == 0o755  # readable by every user of the package
    # Shipping again replaces the heads folder whole: a head the new run lacks does not linger.
    (tmp_path / "heads" / "stale.json").write_text("{}")
    ship(out, tmp_path)
    assert list_heads(tmp_path / "heads") == report.heads and not (tmp_path / "heads" / "stale.json").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    meta = json.loads(card.read_text())
    assert meta["card"]["codebook"]["codes_used"] == result.codes_used and "## Data mix" in (tmp_path / "uniact-mini.md").read_text()

    damaged = bytearray(weights.read_bytes())
    damaged[-1] ^= 0xFF
    weights.write_bytes(bytes(damaged))
    with pytest.raises(UniactError, match="SHA-256 differs from uniact-mini.json"):
        load_embedded(weights, card)
    with pytest.raises(UniactError, match="no finished pretraining run to ship"):
        ship(tmp_path / "empty", tmp_path)


def test_cli_redoes_the_end_of_a_finished_run_and_ships(finished, tmp_path):
    from uniact_adapt_cli.main import app

    recipe, result = finished
    runner = CliRunner()
    invoked = runner.invoke(app, ["pretrain", "--config", str(recipe), "--resume", "--ship", "--ship-dir", str(tmp_path), "--json"])
    assert invoked.exit_code == 0, invoked.output
    report = json.loads(invoked.stdout.strip().splitlines()[-1])
    assert report["steps"] == result.steps and report["codes_used"] == result.codes_used
    assert report["shipped"]["weights"] == str(tmp_path / "uniact-mini.safetensors")
    refused = runner.invoke(app, ["pretrain", "--config", str(recipe)])
    assert isinstance(refused.exception, UniactError) and "pass --resume" in str(refused.exception)


@pytest.mark.timing
def test_shipped_recipe_fits_the_time_budget_and_the_policy_the_latency_budget(tmp_path):
    """Issue 5: training (its goal warm-up included) <= 2 h of the 3 h on 2 cores, i.e. <= 4
    core-hours of work (asserted with a margin for imperfect 2-thread scaling: <= 3); a control
    step <= 15 ms at batch 1. Timed with the benchmark's own code and measures that other load on
    a shared machine does not inflate: a step's CPU time on one thread (training and warm-up), and
    the fastest of 30 control steps on one thread (the benchmark reports the median: 10.5 ms on
    this machine when it is not loaded, benchmarks/results/pretrain_speed.json)."""
    # Imported here: the benchmark sets OpenMP's spin count for its process when it loads.
    from benchmarks import pretrain_speed as benchmark

    recipe = load_pretrain_config(benchmark.RECIPE)
    training, model, domain = benchmark.time_training(recipe, tmp_path, frames_per_domain=200, steps=1, untimed=1, cpu_steps=3)
    policy = benchmark.time_policy_step(model, domain, calls=30)
    assert training["batch_size"] == 64 and training["recipe_epochs_of_200k"] >= 3
    assert training["warmup_steps"] == recipe.goal_warmup_steps  # counted in the core-hours
    assert training["recipe_core_hours"] <= 3.0, training
    assert policy["threads"] == 1 and policy["policy_step_ms_best"] <= 15.0, policy


def domains_per_step(run_folder: Path, domains: list[str]) -> list[str]:
    """Which domain each step trained, read off curves logged every step."""
    with open(run_folder / "curves.csv") as handle:
        rows = list(csv.DictReader(handle))
    return [next(name for name in domains if row[f"train_loss/{name}"]) for row in rows]


@pytest.mark.slow
def test_two_cpu_processes_train_the_same_domains(datasets, tmp_path):
    recipe = write_recipe(tmp_path / "two", datasets, steps=6, log_every=1)
    launched = subprocess.run(
        [
            *TWO_CPU_PROCESSES,
            "pretrain",
            "--config",
            str(recipe),
            "--json",
        ],
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert launched.returncode == 0, launched.stderr[-3000:]
    single = write_recipe(tmp_path / "one", datasets, steps=6, log_every=1)
    run(single)
    names = ["panda_abs_joint", "z1_abs_eef"]
    assert domains_per_step(tmp_path / "two" / "run", names) == domains_per_step(tmp_path / "one" / "run", names)
    assert json.loads((tmp_path / "two" / "run" / "card.json").read_text())["training"]["steps"] == 6


def test_the_goal_is_the_first_object_slot_unsorted_and_follows_the_crop():
    from uniact_adapt.pretraining.trainer import goal_targets

    # One TCP slot, then the instruction's object (first, though right of the other), then another.
    pixels = torch.tensor([[[0.1, 0.2, 1], [0.5, -0.5, 1], [-0.4, 0.3, 1]], [[0.1, 0.2, 1], [-0.6, 0.1, 1], [0.4, 0.3, 1]]])
    goal, mask = goal_targets(pixels, tcp_slots=1, crops=None)
    torch.testing.assert_close(goal, torch.tensor([[0.5, -0.5], [-0.6, 0.1]]))
    assert mask.tolist() == [True, True]
    # The right half of the image, stretched (x' = 2x - 1): the second goal leaves the image.
    right_half = torch.tensor([[0.5, 0.0, 0.5], [0.0, 1.0, 0.0]]).expand(2, 2, 3)
    goal, mask = goal_targets(pixels, tcp_slots=1, crops=right_half)
    torch.testing.assert_close(goal[0], torch.tensor([0.0, -0.5]))
    assert mask.tolist() == [True, False]
    empty = pixels.clone()
    empty[0, 1, 2] = 0
    assert goal_targets(empty, tcp_slots=1, crops=None)[1].tolist() == [False, True]
    # A counterfactual instruction names another object slot: its place is the goal.
    goal, _ = goal_targets(pixels, tcp_slots=1, crops=None, named=torch.tensor([1, 0]))
    torch.testing.assert_close(goal, torch.tensor([[-0.4, 0.3], [-0.6, 0.1]]))
    # The card's first-frame score: nearer the named object than any other in view.
    from uniact_adapt.pretraining.trainer import nearer_the_named_object

    guesses = torch.tensor([[0.3, -0.3], [0.3, 0.3]])
    assert nearer_the_named_object(guesses, pixels, tcp_slots=1).tolist() == [True, False]
    alone = pixels.clone()
    alone[:, 2, 2] = 0
    assert nearer_the_named_object(guesses, alone, tcp_slots=1).tolist() == [False, False]


def test_counterfactuals_are_drawn_alike_by_one_or_two_processes_and_join_the_goal_term(datasets, tmp_path):
    import dataclasses

    from uniact_adapt.pretraining.counterfactuals import PALETTE
    from uniact_adapt.pretraining.trainer import build_model, draw_counterfactuals, prepare_domain

    config = load_pretrain_config(write_recipe(tmp_path, datasets, goal_loss_weight=1.0, goal_counterfactual_share=0.5))
    # Cube colours are read for tasks that name cubes and record their variant (z1's `lift`, hard:
    # three cubes), not for the others (its `push` records no task, panda's `lift` no variant).
    z1 = prepare_domain(config, 1, tmp_path / "recipe.yaml", progress=False)
    lift_frames = torch.as_tensor(z1.frames.store_of == 1)
    assert (z1.object_colours[lift_frames, :3] >= 0).all() and (z1.object_colours[lift_frames, 3:] == -1).all()
    assert (z1.object_colours[~lift_frames] == -1).all()
    domain = prepare_domain(config, 0, tmp_path / "recipe.yaml", progress=False)
    assert (domain.object_colours == -1).all()
    # The test data's images are noise: give every frame two cubes whose colours the instruction's words match.
    frames = dataclasses.replace(domain.frames, instructions=["lift the red cube", "lift the blue cube"])
    colours = torch.full_like(domain.object_colours, -1)
    named_first = torch.as_tensor(frames.instruction_index) == 0
    colours[:, 0] = torch.where(named_first, PALETTE.index("red"), PALETTE.index("blue"))
    colours[:, 1] = torch.where(named_first, PALETTE.index("green"), PALETTE.index("red"))
    domain = dataclasses.replace(domain, frames=frames, object_colours=colours)
    index = domain.train_frames[np.arange(8) % len(domain.train_frames)]

    def drawn(mine: slice):
        return draw_counterfactuals(domain, index, 0.5, torch.Generator().manual_seed(3), mine)

    whole, halves = drawn(slice(0, 8)), [drawn(slice(0, 4)), drawn(slice(4, 8))]
    assert 0 < len(whole.rows) < 8  # about half the frames
    assert torch.cat([halves[0].rows, halves[1].rows + 4]).tolist() == whole.rows.tolist()
    assert halves[0].instructions + halves[1].instructions == whole.instructions
    for row, text in zip(whole.rows.tolist(), whole.instructions):
        original = frames.instructions_of(index[[row]])[0]
        assert text == {"lift the red cube": "lift the green cube", "lift the blue cube": "lift the red cube"}[original]
    assert whole.named.tolist() == [1] * len(whole.rows)

    model = build_model(config, [domain])
    views = domain.frames.views(index)
    plain = pretrain_trainer.domain_loss(model, domain, index, views, "soft", 1.0)[2]["goal"]
    with_counterfactuals = pretrain_trainer.domain_loss(model, domain, index, views, "soft", 1.0, counterfactuals=whole)[2]["goal"]
    assert not torch.isclose(plain, with_counterfactuals)


def test_the_goal_position_term_reads_u_and_trains_only_when_the_recipe_asks(datasets, tmp_path):
    assert all(loss > 0 for loss in curve_of_a_short_run(tmp_path / "on", datasets, "goal_loss", goal_loss_weight=1.0))
    assert curve_of_a_short_run(tmp_path / "off", datasets, "goal_loss") == [0.0, 0.0]
    card = json.loads((tmp_path / "on" / "run" / "card.json").read_text())
    assert card["goal_positions"]["weight"] == 1.0 and 0 < card["goal_positions"]["held_out_error_px"] < 32
    assert 0 <= card["goal_positions"]["first_frames_nearer_named"] <= 1
    assert "Goal position" in (tmp_path / "on" / "run" / "card.md").read_text()
    assert "goal_positions" not in json.loads((tmp_path / "off" / "run" / "card.json").read_text())
    # The term's gradient reaches the extractor through u*: the goal MLP reads u*, not the backbone.
    from uniact_adapt.pretraining.trainer import build_model, prepare_domain

    config = load_pretrain_config(write_recipe(tmp_path / "grad", datasets, goal_loss_weight=1.0))
    domains = [prepare_domain(config, i, tmp_path / "grad" / "recipe.yaml", progress=False) for i in range(len(config.domains))]
    model, domain = build_model(config, domains), domains[0]
    index = domain.train_frames[:4]
    _, _, aids = pretrain_trainer.domain_loss(model, domain, index, domain.frames.views(index), "soft", 1.0)
    aids["goal"].backward()
    assert model.extractor.project[0].weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in model.extractor.vision_backbone.parameters())


def test_the_goal_warmup_trains_the_goal_term_alone_on_first_frames_before_the_recipe(datasets, tmp_path, monkeypatch):
    from uniact_adapt.pretraining.trainer import prepare_domain

    recipe = write_recipe(
        tmp_path, datasets, steps=2, goal_loss_weight=1.0, goal_counterfactual_share=0.5, goal_warmup_steps=4, goal_warmup_frames=2
    )
    config = load_pretrain_config(recipe)
    domain = prepare_domain(config, 0, recipe, progress=False)
    train_episodes = np.unique(domain.frames.episode_index[domain.train_frames])
    assert sorted(domain.goal_warmup_frames) == sorted(i for e in train_episodes for i in domain.frames.episodes[e][:2])

    from uniact_adapt.pretraining.frames import DomainFrames

    stages, places, in_warmup = [], [], []
    original_warmup, original_step, original_images = pretrain_trainer.goal_warmup_step, pretrain_trainer.training_step, DomainFrames.images

    def images(frames, index):
        if in_warmup:  # the warm-up's images: each frame's place in its episode
            places.extend(int(i - frames.episodes[frames.episode_index[i]][0]) for i in index)
        return original_images(frames, index)

    def warmup_step(trained, *args):
        heads = {k: v.clone() for k, v in trained.heads.state_dict().items()}
        trunk = {k: v.clone() for k, v in trained.extractor.state_dict().items()}
        in_warmup.append(True)
        result = original_warmup(trained, *args)
        in_warmup.clear()
        stages.append("warmup")
        assert all(torch.equal(v, trained.heads.state_dict()[k]) for k, v in heads.items())  # no head trains
        assert any(not torch.equal(v, trained.extractor.state_dict()[k]) for k, v in trunk.items())
        return result

    def recipe_step(*args):
        stages.append("recipe")
        return original_step(*args)

    monkeypatch.setattr(pretrain_trainer, "goal_warmup_step", warmup_step)
    monkeypatch.setattr(pretrain_trainer, "training_step", recipe_step)
    monkeypatch.setattr(DomainFrames, "images", images)
    run(recipe)
    assert stages == ["warmup"] * 4 + ["recipe"] * 2
    assert len(places) == 4 * 8 and set(places) <= {0, 1}  # four batches of 8, first two frames only
    rows = list(csv.DictReader(open(config.out / "curves.csv")))
    # Warm-up rows have a goal loss and no head loss; each stage has its own temperature schedule
    # (a row's is that of its last step: 2.0 → 0.5 over 4 warm-up steps, then over 2 recipe steps).
    assert [(r["step"], r["train_loss"] == "", float(r["goal_loss"]) > 0, float(r["temperature"])) for r in rows] == [
        ("2", True, True, 1.625),
        ("4", True, True, 0.875),
        ("6", False, True, 1.25),
    ]
    card = json.loads((config.out / "card.json").read_text())
    assert card["training"]["steps"] == 6 and card["training"]["goal_warmup_steps"] == 4
    assert "the first 4 of them the goal warm-up" in (config.out / "card.md").read_text()


def test_head_refinement_trains_only_the_heads_on_frozen_features_and_resumes_per_head(finished, datasets, tmp_path, monkeypatch):
    recipe = write_recipe(tmp_path, datasets, head_refinement={"steps": 40, "batch_size": 8, "lr": 1e-3})
    out = load_pretrain_config(recipe).out
    run(recipe)
    plain_out = load_pretrain_config(finished[0]).out
    # The pretraining itself is the run without refinement, bit for bit; only the heads change after it.
    extractor_bytes = (out / "extractor.safetensors").read_bytes()
    assert extractor_bytes == (plain_out / "extractor.safetensors").read_bytes()
    card = json.loads((out / "card.json").read_text())
    assert card["codebook"] == json.loads((plain_out / "card.json").read_text())["codebook"]
    for domain in ("panda_abs_joint", "z1_abs_eef"):
        before = load_head(out / ".state" / "unrefined_heads", domain).head.state_dict()
        assert all(torch.equal(value, load_head(plain_out / "heads", domain).head.state_dict()[key]) for key, value in before.items())
        after = load_head(out / "heads", domain).head.state_dict()
        assert not all(torch.equal(value, after[key]) for key, value in before.items())
        loss = card["head_refinement"]["loss"][domain]
        assert loss["train_after"] < loss["train_before"]  # it fits the hard codes and plain views a policy feeds it
    assert card["head_refinement"]["steps"] == 40 and "## Head refinement" in (out / "card.md").read_text()

    def same(first: dict, second: dict) -> bool:
        return all(torch.equal(value, second[key]) for key, value in first.items())

    def refined_again() -> dict:
        """What benchmarks/head_refinement.py rests on: the finished run's extractor and unrefined
        head, refined with the recipe's settings and domain seed, give the run's refined head."""
        config = load_pretrain_config(recipe)
        position = [d.name for d in config.domains].index("z1_abs_eef")
        domain = pretrain_trainer.prepare_domain(config, position, recipe, progress=False)
        head = load_head(out / ".state" / "unrefined_heads", "z1_abs_eef").head
        inputs = refinement.domain_inputs(load_extractor("uniact-mini", checkpoint=out).eval(), domain, progress=False)
        refinement.refine_head(
            head, domain, inputs["train"], config.head_refinement, refinement.domain_seed(config.seed, position), progress=False
        )
        return head.state_dict()

    assert same(refined_again(), load_head(out / "heads", "z1_abs_eef").head.state_dict())

    # Interrupted after the first head: a resumed run keeps that one and refines the other exactly as before.
    refined = {domain: load_head(out / "heads", domain).head.state_dict() for domain in ("panda_abs_joint", "z1_abs_eef")}
    for suffix in (".json", ".safetensors"):
        (out / ".state" / "refined_heads" / f"z1_abs_eef{suffix}").unlink()
    run(recipe, resume=True)
    for domain, state in refined.items():
        assert same(state, load_head(out / "heads", domain).head.state_dict())

    # Resumed with other refinement settings, the finished run refines every head afresh from the
    # unrefined ones, and trains nothing else.
    write_recipe(tmp_path, datasets, head_refinement={"steps": 60, "batch_size": 8, "lr": 1e-3})
    monkeypatch.setattr(pretrain_trainer, "training_step", lambda *args: pytest.fail("a pretraining step ran"))
    run(recipe, resume=True)
    assert (out / "extractor.safetensors").read_bytes() == extractor_bytes
    assert json.loads((out / "card.json").read_text())["head_refinement"]["steps"] == 60
    for domain, state in refined.items():
        assert not same(state, load_head(out / "heads", domain).head.state_dict())
    assert same(refined_again(), load_head(out / "heads", "z1_abs_eef").head.state_dict())
