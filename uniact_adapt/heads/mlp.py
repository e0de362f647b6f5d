"""The official UniAct MLP head: mean-pooled vision tokens ⊕ u* → MLP → action chunk.

With the defaults (one hidden layer of 112, chunk 4, 7-d actions) this is 640 → 112 → GELU →
28 → (4, 7), the layout of the released `libero_mlp.pt` / `bridge_mlp.pt` (74,956 parameters).
If the config sets use_proprio, proprio is appended to the input (the official head has none).
"""

from __future__ import annotations

import torch
from torch import nn

from uniact_adapt.extractors.codebook import CODE_DIM
from uniact_adapt.extractors.vision_backbone import BACKBONE_DIM
from uniact_adapt.heads.base import Head, HeadOutput
from uniact_adapt.heads.config import HeadConfig


class MLPHead(Head):
    def __init__(self, config: HeadConfig, action_dim: int, proprio_dim: int = 0):
        super().__init__(config, action_dim, proprio_dim)
        sizes = [BACKBONE_DIM + CODE_DIM + self.proprio_dim, *config.mlp.hidden_sizes, config.chunk_length * action_dim]
        self.layers = nn.ModuleList(nn.Linear(n_in, n_out) for n_in, n_out in zip(sizes, sizes[1:]))
        self.activation = nn.GELU()

    def forward(self, vision_tokens, u, proprio=None, target_actions=None, past_episode_end=None) -> HeadOutput:
        self.check_inputs(vision_tokens, u, proprio)
        inputs = [vision_tokens.mean(dim=(1, 2)), u]  # mean over every view's every token
        if self.proprio_dim:
            inputs.append(proprio)
        x = torch.cat(inputs, dim=-1)
        for layer in self.layers[:-1]:
            x = self.activation(layer(x))
        x = self.layers[-1](x)
        return HeadOutput(actions=x.view(-1, self.config.chunk_length, self.action_dim))
