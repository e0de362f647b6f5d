"""What every decoder head takes and returns.

A head decodes precomputed inputs, never images: the backbone's vision tokens (B, V, N, 512),
the universal action u* (B, 128) and, if its config says so, proprio (B, P). That is what lets
a head train from cached features on a CPU. It predicts a chunk of normalized actions.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, get_args

import torch
from torch import nn

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.codebook import CODE_DIM
from uniact_adapt.extractors.vision_backbone import BACKBONE_DIM
from uniact_adapt.heads.config import HeadConfig, HeadType
from uniact_adapt.registry import Registry


@dataclass(frozen=True)
class HeadOutput:
    actions: torch.Tensor  # (B, chunk_length, action_dim), in normalized action space
    # KL(q(z | proprio, actions) || N(0, I)), batch mean: only from an ACT head with a CVAE, given target actions.
    kl: torch.Tensor | None = None


class Head(nn.Module, ABC):
    name: ClassVar[str]  # head.yaml's `type`

    def __init__(self, config: HeadConfig, action_dim: int, proprio_dim: int):
        super().__init__()
        if action_dim < 1:
            raise UniactError(f"a head needs at least one action dimension, got {action_dim}")
        if config.use_proprio and proprio_dim < 1:
            raise UniactError("the head config sets use_proprio, but the robot has no proprio dimensions")
        self.config = config
        self.action_dim = action_dim
        self.proprio_dim = proprio_dim if config.use_proprio else 0  # 0: proprio is not an input
        self.num_views = len(config.backbone_cameras)

    @abstractmethod
    def forward(
        self,
        vision_tokens: torch.Tensor,
        u: torch.Tensor,
        proprio: torch.Tensor | None = None,
        target_actions: torch.Tensor | None = None,
        past_episode_end: torch.Tensor | None = None,
    ) -> HeadOutput:
        """vision_tokens (B, V, N, 512), u (B, 128), proprio (B, P) or None. While training,
        target_actions (B, chunk, A) and past_episode_end (B, chunk; True = padding) are passed
        too; only a CVAE head reads them."""

    def check_inputs(self, vision_tokens: torch.Tensor, u: torch.Tensor, proprio: torch.Tensor | None) -> None:
        """Refuse inputs of another shape than the head was built for (e.g. a camera missing at deploy time)."""
        if vision_tokens.ndim != 4 or vision_tokens.shape[1] != self.num_views or vision_tokens.shape[3] != BACKBONE_DIM:
            raise UniactError(
                f"head expects vision tokens (batch, {self.num_views} views, tokens, {BACKBONE_DIM}), got {tuple(vision_tokens.shape)}"
            )
        if u.shape != (vision_tokens.shape[0], CODE_DIM):
            raise UniactError(f"head expects u* of shape (batch, {CODE_DIM}), got {tuple(u.shape)}")
        if self.proprio_dim and (proprio is None or proprio.shape != (u.shape[0], self.proprio_dim)):
            got = None if proprio is None else tuple(proprio.shape)
            raise UniactError(f"head expects proprio of shape (batch, {self.proprio_dim}), got {got}")


# Filled by importing heads.mlp and heads.act (heads.checkpoint does), not by importing all of
# `heads`: heads.official needs transformers, seconds to import. Listed in HeadType's order.
_HEADS: Registry[type[Head]] = Registry("head", order=lambda cls: get_args(HeadType).index(cls.name))
register_head = _HEADS.register


def head_names() -> list[str]:
    return _HEADS.names()


def head_class(name: str) -> type[Head]:
    if name not in _HEADS:
        raise UniactError(f"unknown head type {name!r}; types: {', '.join(head_names())}")
    return _HEADS[name]
