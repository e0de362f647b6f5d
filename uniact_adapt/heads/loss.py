"""The behaviour-cloning loss of a head: Huber on normalized actions, masked only past the episode end.

The official loss also dropped every all-zero action row, which silently discards real idle
steps of a delta interface (a zero action means "hold still"). Here a step is dropped only when
it lies past the end of its episode, where there is no action to imitate.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from uniact_adapt.heads.base import HeadOutput
from uniact_adapt.heads.config import HeadConfig


def masked_huber_loss(predicted: torch.Tensor, target: torch.Tensor, past_episode_end: torch.Tensor, delta: float = 0.1) -> torch.Tensor:
    """Mean Huber loss over the action elements of every chunk step inside its episode.

    predicted, target: (B, chunk, A); past_episode_end: (B, chunk) bool, True where the step is
    padding after the episode's last action. A batch with no valid step gives 0.
    """
    per_element = F.huber_loss(predicted, target, reduction="none", delta=delta)
    per_element = per_element.masked_fill(past_episode_end[..., None], 0.0)
    valid_elements = (~past_episode_end).sum() * predicted.shape[-1]
    return per_element.sum() / valid_elements.clamp(min=1)


@dataclass(frozen=True)
class HeadLoss:
    total: torch.Tensor  # what the optimizer minimizes
    action: torch.Tensor  # the masked Huber term
    kl: torch.Tensor | None  # the CVAE term before weighting, when the head has one


def head_loss(output: HeadOutput, target: torch.Tensor, past_episode_end: torch.Tensor, config: HeadConfig) -> HeadLoss:
    """The training loss of a head's output: masked Huber (config.huber_delta), plus
    config.act.kl_weight × KL for an ACT head with a CVAE."""
    action = masked_huber_loss(output.actions, target, past_episode_end, config.huber_delta)
    if output.kl is None:
        return HeadLoss(total=action, action=action, kl=None)
    return HeadLoss(total=action + config.act.kl_weight * output.kl, action=action, kl=output.kl)
