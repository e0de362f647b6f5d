"""A head's inputs from what the robot observes: camera images + instruction → u* and vision tokens; proprio → normalized proprio.

Training (the feature cache, `training/feature_cache.py`, and the trainer) and acting (`policy.py`)
both compute them here, so a head acts on the inputs it was trained on: u* from head.yaml's
`extractor_camera`, vision tokens from its `backbone_cameras` in that order, proprio normalized
with the head's statistics. Images are (B, 3, H, W) RGB per camera, uint8 or float in [0, 1].
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from uniact_adapt.data.normalization import Normalizer
from uniact_adapt.heads.config import HeadConfig


@dataclass(frozen=True)
class ObservationFeatures:
    u: torch.Tensor  # (B, 128) u*, zeros for a head trained without it
    codes: torch.Tensor | None  # (B,) u*'s codebook indices; None without u*
    tokens: torch.Tensor | None  # (B, V, N, 512) in the backbone's dtype; None without a backbone


@torch.no_grad()
def observation_features(
    extractor,
    head: HeadConfig,
    images: Mapping[str, torch.Tensor],
    instructions: list[str],
    *,
    vision_backbone: nn.Module | None,
    universal_action: bool = True,
    chosen_codes: torch.Tensor | None = None,
) -> ObservationFeatures:
    """u* and vision tokens of a batch of observations. `vision_backbone`: the extractor's, a head's
    fine-tuned copy, or None when a backbone trained with the head encodes the views itself.
    Without `universal_action` (`train --no-universal-action`) u* is zeros and the extractor never runs.
    `chosen_codes` (B,): u* is these codes' codebook entries, not what the extractor picks (`play`)."""
    primary = images[head.extractor_camera]
    if chosen_codes is not None:
        codes = chosen_codes.to(primary.device)
        u = extractor.codebook.embed(codes)
    elif universal_action:
        universal = extractor(primary, instructions, mode="hard")
        u, codes = universal.u, universal.code_index
    else:
        u, codes = torch.zeros(len(instructions), extractor.codebook.embed.embedding_dim, device=primary.device), None
    tokens = None
    if vision_backbone is not None:
        tokens = vision_backbone(torch.stack([images[camera] for camera in head.backbone_cameras], dim=1)).tokens
    return ObservationFeatures(u=u, codes=codes, tokens=tokens)


def normalized_proprio(normalizer: Normalizer, proprio, device: torch.device | str = "cpu") -> torch.Tensor:
    """(..., P) raw proprio (joint positions, then gripper openings) → normalized float32."""
    return torch.as_tensor(normalizer.normalize_proprio(np.asarray(proprio, dtype=np.float64)), dtype=torch.float32, device=device)
