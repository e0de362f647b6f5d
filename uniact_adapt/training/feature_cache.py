"""The feature cache: u* and vision features of every demo frame, computed once per extractor.

With the extractor, codebook and vision backbone frozen, a head's inputs never change during
training, so they are computed once and read back for every step. A cache is keyed by everything
that determines its content: the extractor's weights hash and what else decides its features
(`extractor_inputs`: its config's input size, its processor, its dtype), the dataset's content
fingerprint, the cameras and which dataset key feeds each (`features.yaml`), and what the head reads
(per-view mean features for an MLP head that pools by mean, all tokens for an ACT head or a
grid-pooling MLP head). Any change gives a new key, so an edited dataset, a remapped camera or new
weights never reuse old features, and `--rebuild-cache` only ever replaces the entry of this key.

The features are computed by `heads.inputs.observation_features`, as the policy computes them when it
acts, so a head acts on the inputs it was trained on.

With `train --feature-crops K` the cache holds K + 1 copies of every frame: the frame itself and K
random resized crops with colour jitter (the augmentation of a trained backbone), each with its own
u* and vision features, so a head on frozen features still trains on augmented images.

Files: `<cache dir>/<key>.safetensors` (u, codes, vision) and `<key>.json` (what the key stands for).
The cache dir is `$UNIACT_ADAPT_CACHE` or `~/.cache/uniact-adapt/features`.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pydantic
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file

from uniact_adapt.config import write_safetensors_atomic, write_text_atomic
from uniact_adapt.data.reading import fingerprint_dataset
from uniact_adapt.errors import UniactError
from uniact_adapt.heads.config import HeadConfig
from uniact_adapt.heads.inputs import observation_features
from uniact_adapt.training.augment import augment_views
from uniact_adapt.training.demos import Demos, image_bytes

# 2: keys cover the camera → dataset key mapping and extractor_inputs.
CACHE_FORMAT = 2
BATCH_FRAMES = 64


def cache_dir() -> Path:
    return Path(os.environ.get("UNIACT_ADAPT_CACHE", Path.home() / ".cache" / "uniact-adapt" / "features"))


def vision_mode(head: HeadConfig, backbone_trained: bool = False) -> str:
    """A mean-pooling MLP head only reads the mean of each view's tokens, an ACT head or a
    grid-pooling MLP head every token; when the backbone itself is trained, only u* can be cached."""
    if backbone_trained:
        return "none"
    return "pooled" if head.type == "mlp" and head.mlp.vision_pooling != "grid" else "tokens"


@dataclass(frozen=True)
class CachedFeatures:
    # Without crops; with FeatureCrops each gains a copy axis after N (K + 1 copies, copy 0 the frame
    # itself) and vision is float16, which halves the memory of the copies.
    u: torch.Tensor  # (N, 128) float32
    codes: torch.Tensor  # (N,) int64
    vision: torch.Tensor  # (N, V, n, 512): n = 1 (per-view mean) or the backbone's token count
    key: str


@dataclass(frozen=True)
class FeatureCrops:
    """Augmented copies of every frame: each copy's crops and colour jitter are drawn from the seed,
    the episode, the batch and the copy, so caching split over processes gives the same cache."""

    count: int
    crop_area: tuple[float, float]
    crop_aspect: tuple[float, float]
    seed: int

    def describe(self) -> dict:
        return {"count": self.count, "crop_area": list(self.crop_area), "crop_aspect": list(self.crop_aspect), "seed": self.seed}


def processor_sha256(processor) -> str:
    """Content hash of a transformers processor (tokenizer, chat template, image and video
    resizing and normalization): of the files it saves, which are what a processor folder holds."""
    with tempfile.TemporaryDirectory(prefix="uniact-processor-") as folder:
        processor.save_pretrained(folder)
        return fingerprint_dataset(Path(folder))  # the folder content hash datasets use


def extractor_inputs(extractor, weights_sha256: str) -> dict:
    """Everything about an extractor its features depend on: the weights (`weights_sha256`, from its
    identity) and what the weights hash leaves out: the dtype it computes in, its config (uniact-mini
    resizes camera images to config.image_size), and the official extractor's processor folder."""
    inputs = {"weights_sha256": weights_sha256, "dtype": str(next(extractor.parameters()).dtype)}
    config = getattr(extractor, "config", None)
    if isinstance(config, pydantic.BaseModel):
        inputs["config"] = config.model_dump(mode="json")
    processor = getattr(extractor, "processor", None)
    if processor is not None:
        inputs["processor_sha256"] = processor_sha256(processor)
    return inputs


def cache_key(extractor: dict, demos: Demos, head: HeadConfig, mode: str, crops: FeatureCrops | None = None) -> tuple[str, dict]:
    """`extractor`: `extractor_inputs` of the extractor that computes the features."""
    description = {
        "format": CACHE_FORMAT,
        "extractor": extractor,
        "dataset_fingerprint": demos.fingerprint,
        "extractor_camera": head.extractor_camera,
        "backbone_cameras": list(head.backbone_cameras),
        # Which dataset key feeds each camera the features are computed from (features.yaml).
        "camera_keys": dict(demos.camera_keys),
        "vision": mode,
        "frames": demos.num_frames,
    }
    if crops is not None:  # only then, so caches without crops keep their keys
        description["crops"] = crops.describe()
    key = hashlib.sha256(json.dumps(description, sort_keys=True).encode()).hexdigest()[:32]
    return key, description


@torch.no_grad()
def compute_features(
    extractor, demos: Demos, head: HeadConfig, mode: str, episodes: list[int], progress=None, crops: FeatureCrops | None = None
) -> dict[str, torch.Tensor]:
    """Features of the frames of the given episodes (by position in demos.episodes), in frame order."""
    device = next(extractor.parameters()).device
    # Every camera the features read, stacked as one tensor of views so that crops cut each frame's
    # views together: the extractor's camera is one of the backbone's, or one view more.
    cameras = list(dict.fromkeys([*(head.backbone_cameras if mode != "none" else []), head.extractor_camera]))
    outputs = {"index": [], "u": [], "codes": [], "vision": []}
    for episode in episodes:
        frames = demos.episodes[episode]
        images = torch.stack([demos.episode_images(frames, camera) for camera in cameras], dim=1)
        for start in range(0, len(frames), BATCH_FRAMES):
            batch = slice(start, start + BATCH_FRAMES)
            instructions = [demos.instructions[i] for i in frames[batch]]
            copies = [images[batch]]
            if crops is not None:
                as_bytes = image_bytes(images[batch])
                for copy in range(1, crops.count + 1):
                    generator = torch.Generator().manual_seed(hash((crops.seed, episode, start, copy)) & 0x7FFFFFFF)
                    copies.append(augment_views(as_bytes, generator, crops.crop_area, crops.crop_aspect))
            u, codes, vision = zip(*(_features_of(extractor, head, cameras, views.to(device), instructions, mode) for views in copies))
            if crops is None:
                u, codes, vision = u[0], codes[0], vision[0]
            else:
                u, codes, vision = torch.stack(u, dim=1), torch.stack(codes, dim=1), torch.stack(vision, dim=1).half()
            outputs["index"].append(torch.as_tensor(frames[batch]))
            outputs["u"].append(u)
            outputs["codes"].append(codes)
            outputs["vision"].append(vision)
            if progress is not None:
                progress(len(instructions))
    return {name: torch.cat(parts) for name, parts in outputs.items()}


def _features_of(
    extractor, head: HeadConfig, cameras: list[str], views: torch.Tensor, instructions: list[str], mode: str
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """u*, code indices and vision features of one batch of (B, V, 3, H, W) views of `cameras`, as
    the cache stores them: u* float32, vision per-view means in float32 or every token in float16."""
    images = {camera: views[:, view] for view, camera in enumerate(cameras)}
    # u* is always computed: `--no-universal-action` replaces it by zeros after the cache, which it shares.
    features = observation_features(
        extractor, head, images, instructions, vision_backbone=None if mode == "none" else extractor.vision_backbone
    )
    if mode == "none":
        vision = torch.zeros(len(instructions), 0)
    else:
        vision = features.tokens.mean(dim=2, keepdim=True).float() if mode == "pooled" else features.tokens.half()
    return features.u.float().cpu(), features.codes.cpu(), vision.cpu()


def _paths(key: str, folder: Path) -> tuple[Path, Path]:
    return folder / f"{key}.safetensors", folder / f"{key}.json"


def load_cached(key: str, description: dict, folder: Path) -> CachedFeatures | None:
    """The cache for this key, None when there is none; a damaged or mismatching one is an error."""
    tensors_path, meta_path = _paths(key, folder)
    if not (tensors_path.is_file() and meta_path.is_file()):
        return None
    stale = f"feature cache {tensors_path} is stale or damaged; delete it (or pass --rebuild-cache) to recompute"
    try:
        stored = json.loads(meta_path.read_text())
        tensors = load_file(tensors_path)
    except (json.JSONDecodeError, SafetensorError, OSError):
        raise UniactError(stale) from None
    n = description["frames"]
    if stored != description or {k: v.shape[0] for k, v in tensors.items()} != {"u": n, "codes": n, "vision": n}:
        raise UniactError(stale)
    return CachedFeatures(u=tensors["u"], codes=tensors["codes"], vision=tensors["vision"], key=key)


def save_cached(key: str, description: dict, features: dict[str, torch.Tensor], folder: Path) -> CachedFeatures:
    folder.mkdir(parents=True, exist_ok=True)
    tensors_path, meta_path = _paths(key, folder)
    order = torch.argsort(features["index"])
    tensors = {name: features[name][order].contiguous() for name in ("u", "codes", "vision")}
    if not torch.equal(features["index"][order], torch.arange(description["frames"])):
        raise UniactError("feature computation did not cover every frame exactly once")
    write_safetensors_atomic(tensors, tensors_path)
    write_text_atomic(meta_path, json.dumps(description, sort_keys=True, indent=2) + "\n")
    return CachedFeatures(key=key, **tensors)


def episodes_of_rank(num_episodes: int, rank: int, world_size: int) -> list[int]:
    """Episodes one process computes when caching is split across processes."""
    return list(np.arange(num_episodes)[rank::world_size])
