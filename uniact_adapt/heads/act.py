"""UniAct's ACT decoder head: a transformer over vision tokens, a u* token and a proprio token.

The encoder reads every view's ResNet tokens (width 512, projected only if d_model differs),
one token for u* and one for proprio, with fixed sinusoidal positions; `chunk_length` learned
queries decode the action chunk. The defaults (d 512, 8 heads, 4 encoder / 2 decoder layers,
ff 2048, dropout 0) are the official decoder: about 21.1 M parameters for 2 views + 7-d proprio.

The original ACT's CVAE is optional (`act.use_cvae`, off as in UniAct): while training, an
encoder over [CLS, proprio, target chunk] gives a latent z that enters as one more token, and
the head returns KL(q(z) || N(0, I)); at inference z = 0.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.codebook import CODE_DIM
from uniact_adapt.extractors.vision_backbone import BACKBONE_DIM
from uniact_adapt.heads.base import Head, HeadOutput, register_head
from uniact_adapt.heads.config import HeadConfig


def sinusoidal_positions(length: int, dim: int) -> torch.Tensor:
    """The fixed sin/cos position table of "Attention is all you need", (length, dim)."""
    position = torch.arange(length, dtype=torch.float32)[:, None]
    frequency = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    table = torch.zeros(length, dim)
    table[:, 0::2] = torch.sin(position * frequency)
    table[:, 1::2] = torch.cos(position * frequency[: dim // 2])
    return table


@register_head
class ACTHead(Head):
    name = "act"

    def __init__(self, config: HeadConfig, action_dim: int, proprio_dim: int = 0):
        super().__init__(config, action_dim, proprio_dim)
        act = config.act
        self.vision_proj = nn.Identity() if act.d_model == BACKBONE_DIM else nn.Linear(BACKBONE_DIM, act.d_model)
        self.u_proj = nn.Linear(CODE_DIM, act.d_model)
        self.proprio_proj = nn.Linear(self.proprio_dim, act.d_model) if self.proprio_dim else None
        self.queries = nn.Embedding(config.chunk_length, act.d_model)
        self.transformer = nn.Transformer(
            d_model=act.d_model,
            nhead=act.n_heads,
            num_encoder_layers=act.encoder_layers,
            num_decoder_layers=act.decoder_layers,
            dim_feedforward=act.feedforward,
            dropout=act.dropout,
            batch_first=True,
        )
        self.norm = nn.LayerNorm(act.d_model)
        self.action_out = nn.Linear(act.d_model, action_dim)
        self.latent_encoder = LatentEncoder(config, action_dim, self.proprio_dim) if act.use_cvae else None
        self.latent_proj = nn.Linear(act.latent_dim, act.d_model) if act.use_cvae else None

    def forward(self, vision_tokens, u, proprio=None, target_actions=None, past_episode_end=None) -> HeadOutput:
        self.check_inputs(vision_tokens, u, proprio)
        batch = u.shape[0]
        tokens = [self.vision_proj(vision_tokens.flatten(1, 2)), self.u_proj(u)[:, None]]
        if self.proprio_proj is not None:
            tokens.append(self.proprio_proj(proprio)[:, None])
        kl = None
        if self.latent_encoder is not None:
            if target_actions is None:
                z = u.new_zeros(batch, self.config.act.latent_dim)  # inference: the prior's mean
            else:
                mean, log_var = self.latent_encoder(target_actions, proprio, past_episode_end)
                z = mean + (0.5 * log_var).exp() * torch.randn_like(mean)
                kl = -0.5 * (1 + log_var - mean.square() - log_var.exp()).sum(dim=-1).mean()
            tokens.append(self.latent_proj(z)[:, None])
        source = torch.cat(tokens, dim=1)
        source = source + sinusoidal_positions(source.shape[1], source.shape[2]).to(source)
        decoded = self.transformer(source, self.queries.weight.expand(batch, -1, -1))
        return HeadOutput(actions=self.action_out(self.norm(decoded)), kl=kl)


class LatentEncoder(nn.Module):
    """q(z | proprio, action chunk) of the original ACT: a transformer encoder over
    [CLS, proprio, a_1 .. a_chunk]; the CLS output gives the mean and log-variance of z."""

    def __init__(self, config: HeadConfig, action_dim: int, proprio_dim: int):
        super().__init__()
        act = config.act
        self.chunk_length = config.chunk_length
        self.action_dim = action_dim
        self.cls = nn.Parameter(torch.zeros(1, 1, act.d_model))
        self.action_proj = nn.Linear(action_dim, act.d_model)
        self.proprio_proj = nn.Linear(proprio_dim, act.d_model) if proprio_dim else None
        layer = nn.TransformerEncoderLayer(act.d_model, act.n_heads, act.feedforward, act.dropout, batch_first=True)
        # No nested-tensor fast path: it is a prototype API, and the chunk is a handful of tokens.
        self.encoder = nn.TransformerEncoder(layer, act.encoder_layers, enable_nested_tensor=False)
        self.to_latent = nn.Linear(act.d_model, 2 * act.latent_dim)

    def forward(
        self, actions: torch.Tensor, proprio: torch.Tensor | None, past_episode_end: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        batch = actions.shape[0]
        if actions.shape[1:] != (self.chunk_length, self.action_dim):
            raise UniactError(f"CVAE expects target actions (batch, {self.chunk_length}, {self.action_dim}), got {tuple(actions.shape)}")
        tokens = [self.cls.expand(batch, -1, -1)]
        if self.proprio_proj is not None:
            tokens.append(self.proprio_proj(proprio)[:, None])
        tokens.append(self.action_proj(actions))
        x = torch.cat(tokens, dim=1)
        x = x + sinusoidal_positions(x.shape[1], x.shape[2]).to(x)
        padding = None
        if past_episode_end is not None:  # steps past the episode end are not evidence about z
            never_padded = past_episode_end.new_zeros(batch, x.shape[1] - self.chunk_length)
            padding = torch.cat([never_padded, past_episode_end], dim=1)
        x = self.encoder(x, src_key_padding_mask=padding)
        mean, log_var = self.to_latent(x[:, 0]).chunk(2, dim=-1)
        return mean, log_var
