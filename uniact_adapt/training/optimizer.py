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
        # The fused kernel (CPU and CUDA): the same update in one pass; on the closed-loop MLP head's
        # 0.9M parameters it cut a training step from 16.4 to 10.6 ms (1 thread, loaded 2-core machine).
        return torch.optim.AdamW(parameters, lr=self.lr, betas=self.betas, weight_decay=self.weight_decay, fused=True)
