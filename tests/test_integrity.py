"""Nothing lost, nothing silently wrong (issue 36): non-finite losses, feature-cache keys, --resume
without state, per-head curves, head file pairs, one writer per output, and ship's backup."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file
from test_head_checkpoint import mlp_head

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.mini import MiniConfig, MiniExtractor
from uniact_adapt.extractors.registry import file_sha256, load_embedded
from uniact_adapt.heads.checkpoint import list_heads, load_head, save_head
from uniact_adapt.locking import LockHeld, exclusive
from uniact_adapt.pretraining.card import ship
from uniact_adapt.training import feature_cache, trainer
from uniact_adapt.training.demos import open_demos
from uniact_adapt.training.trainer import NonFiniteLoss, TrainConfig, train_head

HEAD = "airbot_abs_joint"
TINY = dict(steps=2, batch_size=8)


def head_weights(folder: Path, name: str = HEAD) -> dict[str, torch.Tensor]:
    return load_file(folder / f"{name}.safetensors")


# --- 1. A non-finite loss stops training and keeps the last good checkpoint -------------------------


def test_a_nan_loss_stops_training_and_keeps_the_last_good_checkpoint(
    airbot_workspace, demo_dataset, random_extractor, tmp_path, monkeypatch
):
    config = TrainConfig(steps=10, batch_size=8, checkpoint_every=4, validate_every=1000)
    straight = train_head(airbot_workspace, demo_dataset, tmp_path / "straight", random_extractor, config, progress=False)
    calls = {"count": 0}
    real_loss = trainer._loss_of

    def poisoned_at_step_6(*args, **kwargs):
        calls["count"] += 1
        loss = real_loss(*args, **kwargs)
        return loss * float("nan") if calls["count"] == 6 else loss

    monkeypatch.setattr(trainer, "_loss_of", poisoned_at_step_6)
    out = tmp_path / "heads"
    with pytest.raises(
        NonFiniteLoss, match=r"loss is nan .* at step 6; .*the last good checkpoint, step 4, is kept in .*Lower --lr"
    ) as caught:
        train_head(airbot_workspace, demo_dataset, out, random_extractor, config, progress=False)
    assert "\n" not in str(caught.value) and isinstance(caught.value, UniactError)
    assert list_heads(out) == [] and not (out / f"{HEAD}.train.json").exists()  # no head from poisoned weights
    state = json.loads((out / ".train_state" / HEAD / "state.json").read_text())
    assert state["step"] == 4
    assert sorted(p.name for p in out.iterdir()) == [".train_state", f"{HEAD}.curves.csv", f"{HEAD}.curves.png"]  # no temp or lock file
    # The kept state is whole: resumed without the fault, the run ends where an uninterrupted one does.
    monkeypatch.setattr(trainer, "_loss_of", real_loss)
    resumed = train_head(airbot_workspace, demo_dataset, out, random_extractor, config, progress=False, resume=True)
    assert (resumed.steps, resumed.steps_run) == (10, 6) and resumed.train_loss == pytest.approx(straight.train_loss, rel=1e-6)
    for key, value in head_weights(tmp_path / "straight").items():
        torch.testing.assert_close(head_weights(out)[key], value, rtol=0, atol=0)


# --- 2. The feature-cache key covers everything the features depend on ------------------------------


def _key(workspace, dataset, inputs, mode=None, crops=None, **head_edits) -> str:
    workspace = dataclasses.replace(workspace, head=workspace.head.model_copy(update=head_edits))
    demos = open_demos(dataset, workspace, workspace.interface())
    return feature_cache.cache_key(inputs, demos, workspace.head, mode or feature_cache.vision_mode(workspace.head), crops)[0]


def _swapped_cameras(workspace):
    cameras = dict(workspace.features.cameras)
    cameras["primary"], cameras["wrist"] = cameras["wrist"], cameras["primary"]
    return dataclasses.replace(workspace, features=workspace.features.model_copy(update={"cameras": cameras}))


def test_swapping_cameras_in_features_yaml_recomputes_features_and_rebuild_keeps_the_other_entry(
    airbot_workspace, demo_dataset, random_extractor, tmp_path, feature_cache_dir
):
    assert airbot_workspace.head.backbone_cameras == ["primary", "wrist"]
    swapped = _swapped_cameras(airbot_workspace)
    first = train_head(airbot_workspace, demo_dataset, tmp_path / "a", random_extractor, TrainConfig(**TINY), progress=False)
    entry = {path.name: path.read_bytes() for path in feature_cache_dir.iterdir()}
    again = train_head(swapped, demo_dataset, tmp_path / "b", random_extractor, TrainConfig(**TINY), progress=False, rebuild_cache=True)
    assert not first.cache_hit and not again.cache_hit  # the swapped views are computed, not read from the cache
    assert len(list(feature_cache_dir.glob("*.safetensors"))) == 2
    assert all((feature_cache_dir / name).read_bytes() == data for name, data in entry.items())  # --rebuild-cache left it alone


def _mini(image_size: int, like: MiniExtractor | None = None) -> MiniExtractor:
    torch.manual_seed(0)
    model = MiniExtractor(MiniConfig(image_size=image_size))
    if like is not None:
        model.load_state_dict(like.state_dict())
    return model


def test_the_cache_key_changes_with_everything_the_features_depend_on_and_nothing_else(airbot_workspace, demo_dataset):
    workspace = airbot_workspace
    mini = _mini(32)
    inputs = feature_cache.extractor_inputs(mini, "ab" * 32)
    base = _key(workspace, demo_dataset, inputs)
    crops = feature_cache.FeatureCrops(2, (0.5, 1.0), (0.75, 1.333), 0)
    resized = _mini(48, like=mini)
    assert resized.identity() == mini.identity()  # the weights hash alone does not tell the two apart
    changed = {
        "camera mapping": _key(_swapped_cameras(workspace), demo_dataset, inputs),
        "weights": _key(workspace, demo_dataset, feature_cache.extractor_inputs(mini, "cd" * 32)),
        "input image size": _key(workspace, demo_dataset, feature_cache.extractor_inputs(resized, "ab" * 32)),
        "dtype": _key(workspace, demo_dataset, feature_cache.extractor_inputs(_mini(32).to(torch.bfloat16), "ab" * 32)),
        "tokens, not means": _key(workspace, demo_dataset, inputs, mode="tokens"),
        "cameras read": _key(workspace, demo_dataset, inputs, backbone_cameras=["wrist"]),
        "crops": _key(workspace, demo_dataset, inputs, crops=crops),
        "crop area": _key(workspace, demo_dataset, inputs, crops=dataclasses.replace(crops, crop_area=(0.6, 1.0))),
    }
    assert base not in changed.values() and len(set(changed.values())) == len(changed), changed
    unrelated_head = {"chunk_length": 8, "huber_delta": 1.0, "execution": "replan", "use_proprio": False}
    assert _key(workspace, demo_dataset, inputs, **unrelated_head) == base
    # The proprio key, unread without proprio, and a camera no feature is computed from are not features either.
    cameras = {**workspace.features.cameras, "unused": "observation.images.nowhere"}
    unrelated_features = workspace.features.model_copy(update={"state": "observation.other", "cameras": cameras})
    assert _key(dataclasses.replace(workspace, features=unrelated_features), demo_dataset, inputs, **unrelated_head) == base


def test_the_official_extractors_processor_folder_is_part_of_its_cache_inputs():
    from test_official_loader import tiny_processor, tiny_vlm_config

    from uniact_adapt.extractors.uniact_05b import UniAct05B

    def inputs_with(processor) -> dict:
        torch.manual_seed(0)
        return feature_cache.extractor_inputs(UniAct05B(tiny_vlm_config(), processor), "ab" * 32)

    same, again, other = inputs_with(tiny_processor()), inputs_with(tiny_processor()), inputs_with(tiny_processor("right"))
    assert same == again and "processor_sha256" in same
    assert other["processor_sha256"] != same["processor_sha256"]  # padding side: the tokenizer's files differ


# --- 3. --resume without saved state refuses instead of retraining over a finished head -----------


def test_resume_without_saved_state_refuses_to_overwrite_the_head(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    out = tmp_path / "heads"
    train_head(airbot_workspace, demo_dataset, out, random_extractor, TrainConfig(**TINY), progress=False)
    before = {path.name: path.read_bytes() for path in out.iterdir() if path.is_file()}
    shutil.rmtree(out / ".train_state")
    with pytest.raises(
        UniactError,
        match=r"--resume: .*\.train_state/airbot_abs_joint holds no saved training state for head "
        r"'airbot_abs_joint'.*remove them or choose another --out to start afresh",
    ):
        train_head(airbot_workspace, demo_dataset, out, random_extractor, TrainConfig(**TINY), progress=False, resume=True)
    assert {path.name: path.read_bytes() for path in out.iterdir() if path.is_file()} == before
    # Where nothing of the head is there yet (killed before its first checkpoint), --resume starts it.
    fresh = train_head(
        airbot_workspace, demo_dataset, tmp_path / "fresh", random_extractor, TrainConfig(**TINY), progress=False, resume=True
    )
    assert fresh.steps_run == 2


# --- 4. Curves are per head ---------------------------------------------------------------------


def test_each_head_keeps_its_own_curves_and_a_resume_extends_only_its_own(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    out = tmp_path / "heads"
    config = TrainConfig(steps=6, batch_size=8, checkpoint_every=3, validate_every=3)
    train_head(airbot_workspace, demo_dataset, out, random_extractor, config, head_name="a", progress=False)
    train_head(airbot_workspace, demo_dataset, out, random_extractor, config.model_copy(update={"seed": 1}), head_name="b", progress=False)
    a_rows, b_rows = ((out / f"{name}.curves.csv").read_text().splitlines() for name in ("a", "b"))
    assert a_rows != b_rows and (out / "a.curves.png").is_file() and (out / "b.curves.png").is_file()
    assert not (out / "curves.csv").exists()
    train_head(
        airbot_workspace,
        demo_dataset,
        out,
        random_extractor,
        config.model_copy(update={"steps": 9}),
        head_name="a",
        progress=False,
        resume=True,
    )
    extended = (out / "a.curves.csv").read_text().splitlines()
    assert extended[: len(a_rows)] == a_rows and [int(row.split(",")[0]) for row in extended[1:]] == list(range(1, 10))
    assert (out / "b.curves.csv").read_text().splitlines() == b_rows


# --- 5. A head's weights and JSON are one unit --------------------------------------------------


def _two_versions():
    head, metadata = mlp_head()
    newer = mlp_head()[0]
    with torch.no_grad():
        for parameter in newer.parameters():
            parameter.add_(1.0)
    renormalized = metadata.model_copy(
        update={"normalization": metadata.normalization.model_copy(update={"action": {"mean": [5.0] * 7, "std": [2.0] * 7}})}
    )
    return (head, metadata), (newer, renormalized)


def test_a_save_cut_short_before_the_json_leaves_the_old_head_whole(tmp_path, monkeypatch):
    (old, old_metadata), (new, new_metadata) = _two_versions()
    save_head(tmp_path, "h", old, old_metadata)
    import uniact_adapt.heads.checkpoint as checkpoint

    def crash(*args, **kwargs):
        raise KeyboardInterrupt  # killed while the JSON is written

    monkeypatch.setattr(checkpoint, "write_text_atomic", crash)
    with pytest.raises(KeyboardInterrupt):
        save_head(tmp_path, "h", new, new_metadata)
    loaded = load_head(tmp_path, "h")
    assert loaded.metadata == old_metadata
    for key, value in old.state_dict().items():
        torch.testing.assert_close(loaded.head.state_dict()[key], value, rtol=0, atol=0)


def test_a_save_cut_short_after_the_json_is_refused_at_load(tmp_path, monkeypatch):
    (old, old_metadata), (new, new_metadata) = _two_versions()
    save_head(tmp_path, "h", old, old_metadata)
    real_replace = os.replace

    def crash_at_the_weights_rename(source, target):
        if Path(target).name == "h.safetensors":
            raise KeyboardInterrupt  # killed after the JSON, before the new weights are renamed in
        real_replace(source, target)

    monkeypatch.setattr(os, "replace", crash_at_the_weights_rename)
    with pytest.raises(KeyboardInterrupt):
        save_head(tmp_path, "h", new, new_metadata)
    monkeypatch.undo()
    with pytest.raises(
        UniactError, match=r"h\.safetensors: these weights are not the ones h\.json was saved with \(weights_sha256 differs\)"
    ):
        load_head(tmp_path, "h")
    save_head(tmp_path, "h", new, new_metadata)  # saving again repairs it
    assert load_head(tmp_path, "h").metadata == new_metadata


def test_weights_of_another_save_are_refused_and_heads_without_a_hash_still_load(tmp_path):
    (old, old_metadata), (new, new_metadata) = _two_versions()
    save_head(tmp_path / "old", "h", old, old_metadata)
    save_head(tmp_path / "new", "h", new, new_metadata)
    shutil.copy(tmp_path / "new" / "h.safetensors", tmp_path / "old" / "h.safetensors")
    with pytest.raises(UniactError, match="weights_sha256 differs"):
        load_head(tmp_path / "old", "h")
    # A head saved before the hash was recorded loads, unchecked.
    record = json.loads((tmp_path / "new" / "h.json").read_text())
    assert record.pop("weights_sha256") == file_sha256(tmp_path / "new" / "h.safetensors")
    (tmp_path / "new" / "h.json").write_text(json.dumps(record))
    assert load_head(tmp_path / "new", "h").metadata == new_metadata


# --- 6. One writer per dataset and per head ------------------------------------------------------

HOLD_LOCK = """
import sys, time
from uniact_adapt.locking import exclusive
with exclusive(sys.argv[1], "test"):
    print("locked", flush=True)
    time.sleep(120)
"""


def test_a_second_writer_in_this_process_is_refused_with_the_holders_pid(tmp_path):
    lock = tmp_path / ".x.lock"
    with exclusive(lock, "dataset x"):
        with pytest.raises(LockHeld, match=rf"dataset x is being written by pid {os.getpid()} on .*; wait for it to finish"):
            with exclusive(lock, "dataset x"):
                pass
    assert not lock.exists()
    with exclusive(lock, "dataset x"):  # released: the next writer gets it
        assert json.loads(lock.read_text())["pid"] == os.getpid()


def test_a_second_train_is_refused_and_a_dead_holders_lock_is_recovered(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    out = tmp_path / "heads"
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(out / f".{HEAD}.lock")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(LockHeld, match=rf"head '{HEAD}' in .* is being written by pid {holder.pid} "):
            train_head(airbot_workspace, demo_dataset, out, random_extractor, TrainConfig(**TINY), progress=False)
        assert [p.name for p in out.iterdir()] == [f".{HEAD}.lock"]  # nothing written
    finally:
        holder.kill()  # SIGKILL: the holder cannot clean up; its lock file stays behind
        holder.wait()
    assert (out / f".{HEAD}.lock").exists()
    assert train_head(airbot_workspace, demo_dataset, out, random_extractor, TrainConfig(**TINY), progress=False).steps == 2
    assert not (out / f".{HEAD}.lock").exists()


def test_a_lock_file_naming_a_dead_pid_is_taken_over(tmp_path):
    finished = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True, check=True)
    lock = tmp_path / ".demos.lock"
    lock.write_text(json.dumps({"pid": int(finished.stdout), "host": "here", "command": "collect"}))
    with exclusive(lock, "dataset demos"):
        assert json.loads(lock.read_text())["pid"] == os.getpid()


def test_collect_into_a_dataset_being_written_is_refused(airbot_workspace, tmp_path):
    from uniact_adapt.collect import CollectConfig, collect

    demos, staging = tmp_path / "demos", tmp_path / ".demos.staging"
    for folder in (demos, staging):  # the writer's dataset and the staging copy it is adding episodes to
        folder.mkdir()
        (folder / "marker").write_text("kept")
    with exclusive(tmp_path / ".demos.lock", "dataset elsewhere"):  # held as the first collect holds it
        with pytest.raises(LockHeld, match=rf"dataset {demos} is being written by pid {os.getpid()}"):
            collect(airbot_workspace, demos, CollectConfig(episodes=1), resume=True, progress=False)
    assert [p.name for p in demos.iterdir()] == ["marker"] and [p.name for p in staging.iterdir()] == ["marker"]


# --- 7. pretrain --ship keeps the model it replaces ----------------------------------------------


def _fake_run(folder: Path, seed: int, heads: bool) -> Path:
    """A finished pretraining run as `ship` reads it: weights, a card, pretraining heads."""
    torch.manual_seed(seed)
    config = MiniConfig(image_size=32, trunk_channels=[8, 16], backbone_channels=[8, 16], residual_convs=[0, 0], feature_dim=32)
    folder.mkdir(parents=True)
    save_file({k: v.contiguous() for k, v in MiniExtractor(config).state_dict().items()}, folder / "extractor.safetensors")
    card = {
        "name": f"run{seed}",
        "config": {"model": config.model_dump(mode="json")},
        "loss": {},
        "data_mix": {"frames": 1, "episodes": 1, "arms": [], "interfaces": [], "tasks": [], "domains": []},
        "training": {
            "steps": 1,
            "batch_size": 1,
            "wall_seconds": 1.0,
            "epochs": 1.0,
            "seconds_per_step": 1.0,
            "temperature_start": 1.0,
            "temperature_end": 0.5,
        },
        "codebook": {"frames": 1, "codes_used": seed + 1, "perplexity": 1.0, "per_domain": {}},
    }
    (folder / "card.json").write_text(json.dumps(card))
    (folder / "heads").mkdir()
    if heads:
        save_head(folder / "heads", "panda_abs_joint", *mlp_head())
    return folder


def test_ship_keeps_the_model_it_replaces_and_says_how_to_restore_it(tmp_path):
    embedded = tmp_path / "embedded"
    first = ship(_fake_run(tmp_path / "run1", 1, heads=True), embedded)
    assert first.previous is None and first.restore is None
    shipped_before = {path.relative_to(embedded): path.read_bytes() for path in embedded.rglob("*") if path.is_file()}
    second = ship(_fake_run(tmp_path / "run2", 2, heads=False), embedded)
    backup = embedded / "previous" / first.weights_file_sha256[:12]
    assert second.previous == str(backup) and second.weights_file_sha256 != first.weights_file_sha256
    assert {path.relative_to(backup): path.read_bytes() for path in backup.rglob("*") if path.is_file()} == shipped_before
    assert file_sha256(embedded / "uniact-mini.safetensors") == second.weights_file_sha256 and list_heads(embedded / "heads") == []
    # The report's command puts the previous model back, heads and all, and it loads as before.
    subprocess.run(["bash", "-c", second.restore], check=True)
    restored = {
        path.relative_to(embedded): path.read_bytes() for path in embedded.rglob("*") if path.is_file() and "previous" not in path.parts
    }
    assert restored == shipped_before
    load_embedded(embedded / "uniact-mini.safetensors", embedded / "uniact-mini.json")
    assert list_heads(embedded / "heads") == ["panda_abs_joint"]
