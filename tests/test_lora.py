"""Extractor LoRA (`train --extractor-lora R`): what trains, what is stored, and that the policy
rebuilds the trained model exactly."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pydantic
import pytest
import torch
from safetensors.torch import load_file

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.lora import ExtractorLora, lora_spec
from uniact_adapt.extractors.mini import MiniExtractor
from uniact_adapt.heads.checkpoint import EXTRACTOR_LORA_PREFIX, build_head, load_head
from uniact_adapt.heads.config import HeadConfig
from uniact_adapt.policy import Policy
from uniact_adapt.training.trainer import TrainConfig, TrainedModel, train_head

HEAD = "airbot_abs_joint"
LORA = dict(batch_size=8, lr=1e-3, extractor_lora_rank=4)


def train_state(out: Path) -> tuple[dict, dict[str, torch.Tensor]]:
    folder = out / ".train_state" / HEAD
    meta = json.loads((folder / "state.json").read_text())
    return meta, load_file(folder / meta["tensors"])


def observation(policy: Policy) -> dict:
    rng = np.random.default_rng(3)
    config = policy.metadata.head
    cameras = {config.extractor_camera, *config.backbone_cameras}
    return {
        "images": {c: rng.integers(0, 255, (32, 32, 3), dtype=np.uint8) for c in cameras},
        "instruction": "stack the small cube on the cuboid",
        "proprio": rng.normal(size=policy.metadata.inputs.proprio_dim),
    }


def test_only_the_adapters_and_the_head_train(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    before = {k: v.clone() for k, v in random_extractor.state_dict().items()}
    train_head(airbot_workspace, demo_dataset, tmp_path / "heads", random_extractor, TrainConfig(steps=6, **LORA), progress=False)

    assert all(torch.equal(random_extractor.state_dict()[k], v) for k, v in before.items())  # the caller's extractor
    _, metadata, _ = load_head(tmp_path / "heads", HEAD)
    assert metadata.extractor_lora.rank == 4 and metadata.extractor_lora.target_modules == MiniExtractor.lora_target_modules
    stored = load_file(tmp_path / "heads" / f"{HEAD}.safetensors")
    lora_b = [v for k, v in stored.items() if k.startswith(EXTRACTOR_LORA_PREFIX) and ".lora_B." in k]
    assert lora_b and all(v.abs().sum() > 0 for v in lora_b)  # LoRA B starts at zero: nonzero means it trained

    # The resumable state (what the optimizer updated) is the head and the adapters, nothing else.
    meta, tensors = train_state(tmp_path / "heads")
    model_keys = [k.removeprefix("model.") for k in tensors if k.startswith("model.")]
    assert {k.split(".")[0] for k in model_keys} == {"head", "extractor_lora"}
    optimized = {k.split(".")[1] for k in tensors if k.startswith("optimizer.")}
    assert len(optimized) == len(model_keys)

    adapted = copy.deepcopy(random_extractor)
    adapters = ExtractorLora(adapted, lora_spec(adapted, 4))
    trainable = {id(p) for p in adapted.parameters() if p.requires_grad}
    assert trainable == {id(p) for p in adapters.parameters()}
    adapted_layers = [k for k in adapters.state_dict()]
    assert adapted_layers and not any(k.startswith(("codebook", "vision_backbone")) for k in adapted_layers)
    assert any(k.startswith("trunk-") for k in adapted_layers) and any(k.startswith("project-") for k in adapted_layers)


def test_policy_rebuilds_the_trained_model(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    out = tmp_path / "heads"
    train_head(airbot_workspace, demo_dataset, out, random_extractor, TrainConfig(steps=6, **LORA), progress=False)
    policy = Policy.load(airbot_workspace, out)

    # The trained model as the trainer left it: its final resumable state, on a copy of the extractor.
    _, tensors = train_state(out)
    metadata = policy.metadata
    adapted = copy.deepcopy(random_extractor)
    trained = TrainedModel(
        build_head(metadata.head, len(metadata.action_names), metadata.inputs.proprio_dim),
        None,
        ExtractorLora(adapted, lora_spec(adapted, 4)),
    )
    trained.load_state_dict({k.removeprefix("model."): v for k, v in tensors.items() if k.startswith("model.")}, strict=True)
    trained.eval()

    seen = observation(policy)
    image = torch.as_tensor(seen["images"][metadata.head.extractor_camera]).permute(2, 0, 1)[None]
    with torch.no_grad():
        u = trained.extractor_lora(image, [seen["instruction"]])
        assert torch.equal(policy.extractor(image, [seen["instruction"]], mode="hard").u, u)
        base = random_extractor.features(image, [seen["instruction"]])
        assert not torch.allclose(policy.extractor.features(image, [seen["instruction"]]), base)  # the adapters act
        views = torch.stack([torch.as_tensor(seen["images"][c]).permute(2, 0, 1) for c in metadata.head.backbone_cameras])[None]
        tokens = random_extractor.vision_backbone(views).tokens.mean(dim=2, keepdim=True)
        proprio = (
            torch.as_tensor(policy.normalizer.normalize_proprio(seen["proprio"]), dtype=torch.float32)[None]
            if metadata.inputs.proprio_dim
            else None
        )
        expected = policy.normalizer.denormalize_actions(trained.head(tokens, u, proprio).actions[0].double().numpy())
    np.testing.assert_allclose(policy.predict_chunk(seen), expected, rtol=1e-6, atol=1e-6)

    # The fresh extractor under the adapters holds the base weights, unchanged.
    base_state = random_extractor.state_dict()
    policy_state = {k.replace(".base_layer.", "."): v for k, v in policy.extractor.state_dict().items() if ".lora_" not in k}
    assert policy_state.keys() == base_state.keys()
    assert all(torch.equal(policy_state[k], v) for k, v in base_state.items())

    head_json = out / f"{HEAD}.json"
    edited = json.loads(head_json.read_text())
    edited["extractor"]["weights_sha256"] = "0" * 64
    head_json.write_text(json.dumps(edited))
    with pytest.raises(UniactError, match="was trained on extractor uniact-mini-random"):
        Policy.load(airbot_workspace, out)


def test_resume_with_adapters_continues_exactly(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    train_head(airbot_workspace, demo_dataset, tmp_path / "straight", random_extractor, TrainConfig(steps=4, **LORA), progress=False)
    train_head(airbot_workspace, demo_dataset, tmp_path / "split", random_extractor, TrainConfig(steps=2, **LORA), progress=False)
    train_head(
        airbot_workspace, demo_dataset, tmp_path / "split", random_extractor, TrainConfig(steps=4, **LORA), progress=False, resume=True
    )
    straight = load_file(tmp_path / "straight" / f"{HEAD}.safetensors")
    split = load_file(tmp_path / "split" / f"{HEAD}.safetensors")
    assert straight.keys() == split.keys() and any(k.startswith(EXTRACTOR_LORA_PREFIX) for k in straight)
    for key, value in straight.items():
        torch.testing.assert_close(split[key], value, rtol=0, atol=0)


def test_adapters_train_together_with_the_vision_backbone(airbot_workspace, demo_dataset, random_extractor, tmp_path):
    config = TrainConfig(steps=2, train_vision_backbone=True, **LORA)
    train_head(airbot_workspace, demo_dataset, tmp_path / "heads", random_extractor, config, progress=False)
    policy = Policy.load(airbot_workspace, tmp_path / "heads")
    assert policy.metadata.vision_backbone == "fine-tuned" and policy.metadata.extractor_lora.rank == 4
    assert policy.predict_chunk(observation(policy)).shape == (policy.chunk_length, len(policy.action_names))


def test_bad_rank_is_refused_in_one_line(airbot_workspace, demo_dataset):
    with pytest.raises(UniactError, match="train options: extractor_lora_rank: 0 is not allowed"):
        TrainConfig.defaults_for(HeadConfig(), extractor_lora_rank=0)
    with pytest.raises(pydantic.ValidationError):
        TrainConfig(extractor_lora_rank=-1)
    with pytest.raises(UniactError, match="--extractor-lora adapts u\\*, which --no-universal-action replaces"):
        TrainConfig.defaults_for(HeadConfig(), extractor_lora_rank=4, universal_action=False)
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "uniact_adapt_cli.main",
            "train",
            str(airbot_workspace.root),
            "--dataset",
            str(demo_dataset),
            "--extractor-lora",
            "0",
        ],
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 1
    assert run.stderr.strip() == "error: train options: extractor_lora_rank: 0 is not allowed: Input should be greater than 0"
