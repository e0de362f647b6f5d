"""Extractor LoRA (`train --extractor-lora R`): low-rank PEFT adapters on the extractor's feature
network train with the head, so u* itself adapts to the new robot.

The codebook and the base weights stay frozen (they are fixed by the extractor's weights hash,
which the head checkpoint records); only the adapters and the head train, and the adapters are
stored with the head. u* changes as the adapters train, so it is recomputed every step from the
raw primary-camera images instead of being read from the feature cache. `Policy.load` adapts a
fresh extractor alike from the spec the head checkpoint records, so the adapters live here, with
the extractor, for training and the policy both.
"""

from __future__ import annotations

import warnings

import pydantic
import torch
from torch import nn

from uniact_adapt.config import StrictModel
from uniact_adapt.errors import UniactError

ADAPTER_NAME = "default"  # peft's name for a model's only adapter
# The temperature official pretraining ends at: the softmax whose gradient stands in for the argmax's.
STRAIGHT_THROUGH_TEMPERATURE = 0.5


class ExtractorLoraSpec(StrictModel):
    """The extractor's LoRA adapters (`train --extractor-lora R`), stored in the head's weights file."""

    rank: pydantic.PositiveInt
    alpha: pydantic.PositiveFloat
    target_modules: str = pydantic.Field(min_length=1)  # regex over module paths, as peft matches it


def lora_spec(extractor, rank: int) -> ExtractorLoraSpec:
    """Adapters of `rank` on the layers the extractor names; alpha = rank keeps the update's scale 1."""
    if extractor.lora_target_modules is None:
        raise UniactError(f"extractor {extractor.name} does not name LoRA target modules; --extractor-lora needs them")
    return ExtractorLoraSpec(rank=rank, alpha=rank, target_modules=extractor.lora_target_modules)


class ExtractorLora(nn.Module):
    """Injects LoRA adapters into `extractor` (in place) and holds them: this module's parameters and
    state are the adapters alone, so the optimizer, DDP and the resumable state never carry the
    frozen base weights (3.6 GB for UniAct-0.5B). State keys are the adapted layers' module paths
    with '.' written '-' (a submodule name cannot hold a dot)."""

    def __init__(self, extractor, spec: ExtractorLoraSpec):
        super().__init__()
        self.spec = spec
        with warnings.catch_warnings():  # peft warns about the transformers version this package pins
            warnings.simplefilter("ignore", FutureWarning)
            from peft import LoraConfig, inject_adapter_in_model
            from peft.tuners.lora import LoraLayer

        config = LoraConfig(r=spec.rank, lora_alpha=spec.alpha, target_modules=spec.target_modules, lora_dropout=0.0)
        inject_adapter_in_model(config, extractor, adapter_name=ADAPTER_NAME)  # also freezes every other weight
        for path, layer in extractor.named_modules():
            if isinstance(layer, LoraLayer):
                self.add_module(path.replace(".", "-"), nn.ModuleDict({"lora_A": layer.lora_A, "lora_B": layer.lora_B}))
        # Adapters train in fp32 even on a bf16 extractor: bf16 AdamW steps would round away.
        self.float()
        # Not a submodule: its base weights stay out of parameters() and state_dict().
        object.__setattr__(self, "extractor", extractor)

    def forward(self, images: torch.Tensor, instructions: list[str]) -> torch.Tensor:
        """u* (B, 128) of the adapted extractor, by straight-through: forward, exactly the embedding
        of the argmax code that the policy's hard mode computes; backward, the gradient of a softmax
        mixture of the codes at a fixed low temperature. The extractor's soft mode (Gumbel-softmax)
        would train the head on noisy mixtures the policy never produces, and its noise would make a
        run depend on how the batch is split over processes."""
        codebook = self.extractor.codebook
        logits = codebook.pre_proj(self.extractor.features(images, instructions)).float()
        hard = codebook.embed(logits.argmax(dim=-1)).float()
        soft = torch.softmax(logits / STRAIGHT_THROUGH_TEMPERATURE, dim=-1) @ codebook.embed.weight.float()
        return hard + (soft - soft.detach())  # adds an exact zero forward
