"""Image augmentation of the official fast-adaptation recipe, for training a vision backbone.

RandomResizedCrop (area 0.5-1 of the image, aspect 3/4-4/3, resized back) and ColorJitter
(brightness, contrast, saturation each ×0.6-1.4), drawn per image from the trainer's seeded
generator so resumed runs repeat them. The paper's random horizontal flip is left out: mirroring
the image without mirroring the action teaches a position-controlled arm the wrong side.

The whole batch is cropped by one `grid_sample` (bilinear) and jittered by tensor arithmetic:
per-image torchvision calls took longer than the backbone's forward pass on CPU.
"""

from __future__ import annotations

import math

import pydantic
import torch
import torch.nn.functional as F

from uniact_adapt.config import StrictModel

CROP_AREA = (0.5, 1.0)
CROP_ASPECT = (3 / 4, 4 / 3)
JITTER = (0.6, 1.4)
# ITU-R 601 luma weights, as torchvision's rgb_to_grayscale.
LUMA = (0.299, 0.587, 0.114)


class CropSettings(StrictModel):
    """The random resized crops of a config that trains a backbone (head training, pretraining)."""

    # The fraction of the image's area kept and the crop's width/height ratio (official: 0.5-1 and
    # 3/4-4/3). With a fixed camera and absolute targets, smaller crops move the objects in the
    # image while the action stays the same.
    crop_area: tuple[float, float] = CROP_AREA
    crop_aspect: tuple[float, float] = CROP_ASPECT

    @pydantic.field_validator("crop_area", "crop_aspect")
    @classmethod
    def _ordered_range(cls, value: tuple[float, float], info: pydantic.ValidationInfo) -> tuple[float, float]:
        low, high = value
        if not 0 < low <= high or (info.field_name == "crop_area" and high > 1):
            allowed = "0 < low <= high <= 1" if info.field_name == "crop_area" else "0 < low <= high"
            raise ValueError(f"({low}, {high}) is not a range: {allowed}")
        return value


def _between(low: float, high: float, draws: torch.Tensor) -> torch.Tensor:
    return low + (high - low) * draws


def augment_views(
    views: torch.Tensor,
    generator: torch.Generator,
    crop_area: tuple[float, float] = CROP_AREA,
    crop_aspect: tuple[float, float] = CROP_ASPECT,
) -> torch.Tensor:
    """(B, V, 3, H, W) uint8 views → float [0, 1] augmented views of the same size.

    Each image gets a crop covering a fraction of its area drawn from `crop_area` with a width/height
    ratio drawn log-uniformly from `crop_aspect` (clipped to the image), resized back to H×W."""
    return augment_views_and_crops(views, generator, crop_area, crop_aspect)[0]


def positions_after_crop(positions: torch.Tensor, crops: torch.Tensor) -> torch.Tensor:
    """(B·V, N, 2) image positions (x, y from -1 to 1 across the image) → where the crops of
    `augment_views_and_crops` (B·V, 2, 3) put them in the augmented images."""
    scale, offset = torch.diagonal(crops[:, :, :2], dim1=1, dim2=2), crops[:, :, 2]
    return (positions - offset[:, None]) / scale[:, None]


def augment_views_and_crops(
    views: torch.Tensor,
    generator: torch.Generator,
    crop_area: tuple[float, float] = CROP_AREA,
    crop_aspect: tuple[float, float] = CROP_ASPECT,
) -> tuple[torch.Tensor, torch.Tensor]:
    """`augment_views`, and each image's crop as the (B·V, 2, 3) affine map from augmented to
    original image coordinates (see `positions_after_crop`)."""
    batch, num_views, _, height, width = views.shape
    images = views.flatten(0, 1).float() / 255.0
    count = images.shape[0]
    draws = torch.rand(count, 7, generator=generator)
    area = _between(*crop_area, draws[:, 0])
    ratio = torch.exp(_between(math.log(crop_aspect[0]), math.log(crop_aspect[1]), draws[:, 1]))
    # Fractions of the image's width and height the crop spans.
    crop_w = torch.sqrt(area * ratio * height / width).clamp(max=1.0)
    crop_h = torch.sqrt(area / ratio * width / height).clamp(max=1.0)
    left, top = draws[:, 2] * (1 - crop_w), draws[:, 3] * (1 - crop_h)
    # grid_sample's normalized coordinates run from -1 to 1 across the image.
    theta = torch.zeros(count, 2, 3)
    theta[:, 0, 0], theta[:, 0, 2] = crop_w, 2 * left + crop_w - 1
    theta[:, 1, 1], theta[:, 1, 2] = crop_h, 2 * top + crop_h - 1
    grid = F.affine_grid(theta, [count, 3, height, width], align_corners=False)
    images = F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)

    brightness, contrast, saturation = (_between(*JITTER, draws[:, i]).view(count, 1, 1, 1) for i in (4, 5, 6))
    luma = torch.tensor(LUMA).view(1, 3, 1, 1)
    images = (images * brightness).clamp(0.0, 1.0)
    mean_gray = (images * luma).sum(dim=1, keepdim=True).mean(dim=(2, 3), keepdim=True)
    images = ((images - mean_gray) * contrast + mean_gray).clamp(0.0, 1.0)
    gray = (images * luma).sum(dim=1, keepdim=True)
    images = ((images - gray) * saturation + gray).clamp(0.0, 1.0)
    return images.view(batch, num_views, 3, height, width), theta
