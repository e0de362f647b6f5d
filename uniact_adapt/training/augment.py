"""Image augmentation of the official fast-adaptation recipe, for training a vision backbone.

RandomResizedCrop (scale 0.5-1, aspect 3/4-4/3, bicubic) and ColorJitter (brightness, contrast,
saturation each ×0.6-1.4), drawn per image from the trainer's seeded generator so resumed runs
repeat them. The paper's random horizontal flip is left out: mirroring the image without
mirroring the action teaches a position-controlled arm the wrong side.
"""

from __future__ import annotations

import math

import torch
import torchvision.transforms.v2.functional as TF

SCALE = (0.5, 1.0)
RATIO = (3 / 4, 4 / 3)
JITTER = (0.6, 1.4)


def _uniform(generator: torch.Generator, low: float, high: float) -> float:
    return low + (high - low) * float(torch.rand((), generator=generator))


def _crop_box(height: int, width: int, generator: torch.Generator) -> tuple[int, int, int, int]:
    for _ in range(10):
        area = height * width * _uniform(generator, *SCALE)
        ratio = math.exp(_uniform(generator, math.log(RATIO[0]), math.log(RATIO[1])))
        w, h = round(math.sqrt(area * ratio)), round(math.sqrt(area / ratio))
        if 0 < w <= width and 0 < h <= height:
            top = int(torch.randint(height - h + 1, (), generator=generator))
            left = int(torch.randint(width - w + 1, (), generator=generator))
            return top, left, h, w
    return 0, 0, height, width


def augment_views(views: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """(B, V, 3, H, W) uint8 views → float [0, 1] augmented views of the same size."""
    batch, num_views, _, height, width = views.shape
    images = views.flatten(0, 1).float() / 255.0
    out = torch.empty_like(images)
    for i, image in enumerate(images):
        top, left, h, w = _crop_box(height, width, generator)
        image = TF.resized_crop(image, top, left, h, w, [height, width], interpolation=TF.InterpolationMode.BICUBIC, antialias=True)
        image = TF.adjust_brightness(image, _uniform(generator, *JITTER))
        image = TF.adjust_contrast(image, _uniform(generator, *JITTER))
        image = TF.adjust_saturation(image, _uniform(generator, *JITTER))
        out[i] = image.clamp(0.0, 1.0)
    return out.view(batch, num_views, 3, height, width)
