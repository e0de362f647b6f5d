"""What head adaptation and pretraining share about optimization: AdamW with gradient clipping,
over `steps` batches of `batch_size` (each trainer's config sets its own defaults)."""

from __future__ import annotations

import pydantic
import torch

from uniact_adapt.config import StrictModel


class OptimizerSettings(StrictModel):
    steps: pydantic.PositiveInt
    batch_size: pydantic.PositiveInt
    lr: pydantic.PositiveFloat
    betas: tuple[float, float] = (0.9, 0.95)
    weight_decay: pydantic.NonNegativeFloat = 0.0
    grad_clip: pydantic.PositiveFloat = 1.0

    def adamw(self, parameters) -> torch.optim.AdamW:
        return torch.optim.AdamW(parameters, lr=self.lr, betas=self.betas, weight_decay=self.weight_decay)
