"""The shared vision backbone: a ResNet18 trunk that turns every camera view into 7×7 tokens for the heads.

Parameter names are timm's `resnet18` without classifier (`conv1, bn1, layer1..layer4`), which
is how the official checkpoint stores them; torchvision's resnet18 has the same names and
layout. Weights come from a checkpoint, never from a download.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
import torchvision
from torch import nn

from uniact_adapt.errors import UniactError

BACKBONE_DIM = 512
BACKBONE_IMAGE_SIZE = 224
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def to_unit_float(images: torch.Tensor) -> torch.Tensor:
    """RGB images as float in [0, 1]: uint8 is divided by 255, floating point is taken as already in [0, 1]."""
    if images.dtype == torch.uint8:
        return images.float() / 255.0
    if images.is_floating_point():
        return images
    raise UniactError(f"images must be uint8 (0-255) or float (0-1), got {images.dtype}")


@dataclass(frozen=True)
class VisionFeatures:
    tokens: torch.Tensor  # (B, V, N, 512): N = 49 tokens per view at 224²
    pooled: torch.Tensor  # (B, 512): mean over all V×N tokens, the MLP head's vision input


class ResNet18Backbone(nn.Module):
    """(B, V, 3, H, W) RGB views, uint8 or float in [0, 1] → per-view tokens and their mean.

    Views are resized to 224² (bicubic) unless already that size, then ImageNet-normalized.
    """

    def __init__(self):
        super().__init__()
        resnet = torchvision.models.resnet18(weights=None)
        self.conv1, self.bn1, self.relu, self.maxpool = resnet.conv1, resnet.bn1, resnet.relu, resnet.maxpool
        self.layer1, self.layer2, self.layer3, self.layer4 = resnet.layer1, resnet.layer2, resnet.layer3, resnet.layer4

    def forward(self, views: torch.Tensor) -> VisionFeatures:
        if views.ndim != 5 or views.shape[2] != 3:
            raise UniactError(f"backbone input must be (batch, views, 3, height, width), got {tuple(views.shape)}")
        batch, num_views = views.shape[:2]
        weight = self.conv1.weight
        # Preprocessing in fp32 whatever the weights' dtype: the normalization constants are not rounded to bf16.
        x = to_unit_float(views.flatten(0, 1)).to(weight.device, torch.float32)
        if x.shape[-2:] != (BACKBONE_IMAGE_SIZE, BACKBONE_IMAGE_SIZE):
            x = F.interpolate(x, size=(BACKBONE_IMAGE_SIZE, BACKBONE_IMAGE_SIZE), mode="bicubic", antialias=True)
            x = x.clamp(0.0, 1.0)  # bicubic overshoots at edges
        mean = torch.tensor(IMAGENET_MEAN, device=x.device).view(1, 3, 1, 1)
        std = torch.tensor(IMAGENET_STD, device=x.device).view(1, 3, 1, 1)
        x = ((x - mean) / std).to(weight.dtype)
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))  # (B·V, 512, 7, 7)
        tokens = x.flatten(2).transpose(1, 2).reshape(batch, num_views, -1, BACKBONE_DIM)
        return VisionFeatures(tokens=tokens, pooled=tokens.mean(dim=(1, 2)))
