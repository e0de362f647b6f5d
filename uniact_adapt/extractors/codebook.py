"""The universal action codebook: a VLM feature chooses one of 256 learned 128-d codes, u*.

`hard` mode is the argmax of the code logits (frozen adaptation: deterministic, no gradient);
`soft` mode is a Gumbel-softmax mixture of the codes (pretraining: differentiable, noisy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

NUM_CODES = 256
CODE_DIM = 128
# The official model runs the soft path at this fixed temperature at inference ("aligned with training").
INFERENCE_TEMPERATURE = 1.4

CodeMode = Literal["hard", "soft"]


@dataclass(frozen=True)
class UniversalAction:
    """What the extractor says about a batch of (image, instruction) pairs."""

    code_logits: torch.Tensor  # (B, 256): log p(u | o, g) up to a constant
    code_index: torch.Tensor  # (B,) int64: the chosen code (argmax of the logits, or of the Gumbel weights)
    u: torch.Tensor  # (B, 128): the universal action u*
    # Mean KL(p(u | o, g) || uniform) over the batch. Logged only: the official recipe weighs it
    # 5e-4 and never adds it to the loss, so neither does anything here.
    kl_to_uniform: torch.Tensor


class UniversalActionCodebook(nn.Module):
    """Logit projection + code table. Parameter names (`pre_proj`, `embed`) are the official ones."""

    def __init__(self, feature_dim: int, num_codes: int = NUM_CODES, code_dim: int = CODE_DIM):
        super().__init__()
        self.pre_proj = nn.Linear(feature_dim, num_codes)
        self.embed = nn.Embedding(num_codes, code_dim)

    def forward(self, features: torch.Tensor, mode: CodeMode = "hard", temperature: float = INFERENCE_TEMPERATURE) -> UniversalAction:
        """features: (B, feature_dim). `temperature` is used by the soft mode only."""
        if mode == "hard":
            # No gradient reaches the extractor or the codebook: they stay frozen during adaptation.
            with torch.no_grad():
                logits = self.pre_proj(features)
                index = logits.argmax(dim=-1)
                return UniversalAction(logits, index, self.embed(index), kl_to_uniform(logits))
        if mode == "soft":
            if temperature <= 0:
                raise ValueError(f"Gumbel-softmax temperature must be positive, got {temperature}")
            logits = self.pre_proj(features)
            # Gumbel noise is sampled in eval mode too, as in the official model.
            weights = F.gumbel_softmax(logits, tau=temperature, hard=False)
            u = weights @ self.embed.weight
            return UniversalAction(logits, weights.argmax(dim=-1), u, kl_to_uniform(logits))
        raise ValueError(f"unknown codebook mode {mode!r} (expected 'hard' or 'soft')")


def kl_to_uniform(logits: torch.Tensor) -> torch.Tensor:
    """Batch mean of KL(softmax(logits) || uniform): 0 when every code is equally likely."""
    log_p = logits.float().log_softmax(dim=-1)
    return (log_p.exp() * (log_p + math.log(logits.shape[-1]))).sum(dim=-1).mean()


# How much a frame's own uncertainty counts against the batch's spread over the codes. At 1 (the
# mutual information) frames grew sure of their codes before they spread: 13-18 codes in use by
# step 500; at 0 every frame's distribution went flat instead (both measured on the shipped recipe).
FRAME_ENTROPY_WEIGHT = 0.25


def codebook_usage_penalty(logits: torch.Tensor) -> torch.Tensor:
    """log(num_codes) − H(mean code distribution of the batch) + FRAME_ENTROPY_WEIGHT × mean H(each
    frame's code distribution): 0 when every frame is sure of its code and the batch spreads evenly
    over the codes; log(num_codes) when every frame picks the same code (collapse), and
    FRAME_ENTROPY_WEIGHT × log(num_codes) when every frame is unsure of all codes."""
    log_p = logits.float().log_softmax(dim=-1)
    p = log_p.exp()
    mean = p.mean(dim=0)
    marginal_entropy = -(mean * mean.clamp_min(1e-12).log()).sum()
    frame_entropy = -(p * log_p).sum(dim=-1).mean()
    return math.log(logits.shape[-1]) - marginal_entropy + FRAME_ENTROPY_WEIGHT * frame_entropy


@dataclass
class TemperatureSchedule:
    """Gumbel-softmax temperature of soft-mode training: linear from `start` to `end` over
    `total_steps`, then held at `end` (official pretraining: 2.0 → 0.5 over the run).

    The trainer reads `temperature` for a forward pass and calls `step()` once per training step;
    `steps_done` is plain state, so resuming a run means restoring that one number.
    """

    total_steps: int
    start: float = 2.0
    end: float = 0.5
    steps_done: int = 0

    def __post_init__(self) -> None:
        if self.total_steps < 1:
            raise ValueError(f"total_steps must be at least 1, got {self.total_steps}")
        if self.start <= 0 or self.end <= 0:
            raise ValueError(f"temperatures must be positive, got start={self.start}, end={self.end}")

    @property
    def temperature(self) -> float:
        progress = min(self.steps_done / self.total_steps, 1.0)
        return self.start + (self.end - self.start) * progress

    def step(self) -> None:
        self.steps_done += 1
