"""The official UniAct MLP head: pooled vision tokens ⊕ u* → MLP → action chunk.

With the defaults (mean pooling, one hidden layer of 112, chunk 4, 7-d actions) this is
640 → 112 → GELU → 28 → (4, 7), the layout of the released `libero_mlp.pt` / `bridge_mlp.pt`
(74,956 parameters). If the config sets use_proprio, proprio is appended to the input (the
official head has none); `mlp.vision_pooling` chooses how the tokens are pooled.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.codebook import CODE_DIM
from uniact_adapt.extractors.vision_backbone import BACKBONE_DIM
from uniact_adapt.heads.base import Head, HeadOutput, register_head
from uniact_adapt.heads.config import HeadConfig, VisionPooling

GRID_SIDE = 3


def pooled_width(pooling: VisionPooling, num_views: int) -> int:
    """Width of `pool_vision`'s output."""
    return BACKBONE_DIM * {"mean": 1, "view_mean": num_views, "grid": num_views * GRID_SIDE**2}[pooling]


def pool_vision(tokens: torch.Tensor, pooling: VisionPooling) -> torch.Tensor:
    """(B, V, N, 512) tokens of a square N-token layout (row-major, as backbones flatten) → (B, width)."""
    if pooling == "mean":
        return tokens.mean(dim=(1, 2))
    if pooling == "view_mean":
        return tokens.mean(dim=2).flatten(1)
    batch, views, count, width = tokens.shape
    side = math.isqrt(count)
    if side * side != count or side < GRID_SIDE:
        raise UniactError(f"grid pooling needs a square layout of at least {GRID_SIDE}×{GRID_SIDE} tokens per view, got {count}")
    maps = tokens.transpose(2, 3).reshape(batch * views, width, side, side)
    grid = F.adaptive_avg_pool2d(maps, GRID_SIDE).flatten(2).transpose(1, 2)  # (B·V, 9, 512), row-major
    return grid.reshape(batch, -1)


@register_head
class MLPHead(Head):
    name = "mlp"

    def __init__(self, config: HeadConfig, action_dim: int, proprio_dim: int = 0):
        super().__init__(config, action_dim, proprio_dim)
        vision_width = pooled_width(config.mlp.vision_pooling, self.num_views)
        sizes = [vision_width + CODE_DIM + self.proprio_dim, *config.mlp.hidden_sizes, config.chunk_length * action_dim]
        self.layers = nn.ModuleList(nn.Linear(n_in, n_out) for n_in, n_out in zip(sizes, sizes[1:]))
        self.activation = nn.GELU()

    def forward(self, vision_tokens, u, proprio=None, target_actions=None, past_episode_end=None) -> HeadOutput:
        self.check_inputs(vision_tokens, u, proprio)
        inputs = [pool_vision(vision_tokens, self.config.mlp.vision_pooling), u]
        if self.proprio_dim:
            inputs.append(proprio)
        x = torch.cat(inputs, dim=-1)
        for layer in self.layers[:-1]:
            x = self.activation(layer(x))
        x = self.layers[-1](x)
        return HeadOutput(actions=x.view(-1, self.config.chunk_length, self.action_dim))
