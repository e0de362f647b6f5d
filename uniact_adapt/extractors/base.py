"""The extractor interface: (primary image, instruction) → universal action, plus the shared vision backbone.

Every extractor (the official UniAct-0.5B, an embedded one) is an `Extractor`: it computes one
feature vector per sample, the codebook turns it into u*, and the ResNet18 backbone encodes the
camera views that heads look at. Heads never see the extractor itself, only its outputs, so
they can train from cached features.

Images everywhere are RGB, channels first: uint8 in 0-255 or float in [0, 1].
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import pydantic
import torch
from torch import nn

from uniact_adapt.config import StrictModel
from uniact_adapt.extractors.codebook import INFERENCE_TEMPERATURE, CodeMode, UniversalAction, UniversalActionCodebook
from uniact_adapt.extractors.vision_backbone import ResNet18Backbone, VisionFeatures
from uniact_adapt.extractors.weights import state_dict_sha256


class ExtractorIdentity(StrictModel):
    """Which extractor produced a head's inputs: a head only fits the weights it was trained on."""

    name: str
    weights_sha256: str = pydantic.Field(pattern=r"^[0-9a-f]{64}$")


class Extractor(nn.Module, ABC):
    name: ClassVar[str]
    # The feature network's layers `train --extractor-lora` adapts: a regex that must match a
    # module's whole path (peft's rule). Never the codebook or the vision backbone. None: no LoRA.
    lora_target_modules: ClassVar[str | None] = None

    def __init__(self, feature_dim: int, vision_backbone: nn.Module | None = None):
        """`vision_backbone` maps (B, V, 3, H, W) views to VisionFeatures of 512-wide tokens;
        the official ResNet18 unless the extractor brings its own."""
        super().__init__()
        self.codebook = UniversalActionCodebook(feature_dim)
        self.vision_backbone = vision_backbone if vision_backbone is not None else ResNet18Backbone()
        # Dtype the weights were stored in; identity() hashes in it (None: as they are now).
        self.weights_dtype: torch.dtype | None = None

    @abstractmethod
    def features(self, images: torch.Tensor, instructions: list[str]) -> torch.Tensor:
        """(B, 3, H, W) primary-camera images and B instructions → (B, feature_dim) features."""

    def forward(
        self,
        images: torch.Tensor,
        instructions: list[str],
        mode: CodeMode = "hard",
        temperature: float = INFERENCE_TEMPERATURE,
    ) -> UniversalAction:
        """u* for each (image, instruction). `hard`: argmax code, no gradient; `soft`: Gumbel-softmax
        at `temperature` (a TemperatureSchedule's value while training)."""
        if len(instructions) != images.shape[0]:
            raise ValueError(f"{images.shape[0]} images but {len(instructions)} instructions")
        if mode == "hard":
            with torch.no_grad():  # frozen: no activations kept for a backward pass
                return self.codebook(self.features(images, instructions), "hard")
        return self.codebook(self.features(images, instructions), mode, temperature)

    def encode_views(self, views: torch.Tensor) -> VisionFeatures:
        """(B, V, 3, H, W) camera views → per-view tokens (B, V, N, 512) and pooled (B, 512)."""
        return self.vision_backbone(views)

    def identity(self) -> ExtractorIdentity:
        """Name and weights fingerprint (hashes every tensor: about a second per GB)."""
        return ExtractorIdentity(name=self.name, weights_sha256=state_dict_sha256(self.state_dict(), self.weights_dtype))
