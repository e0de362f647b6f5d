"""Counterfactual instructions for the goal-position term: the same image, another cube named.

In the recorded data every scene comes with one instruction, so a network can learn where "the
named cube" is by recognising the scene (it does: it places the goal to a pixel on training
episodes and at chance on held-out ones) and never read the colour word. Naming another cube of
the same image, with that cube's place as the goal, takes that shortcut away.

A cube's colour is read from the image, at its recorded position on the episode's first frame
(the nearest palette colour in chromaticity, so lighting's brightness does not matter). Only
the cubes a task says can stand in for the named one (`Task.nameable_cubes`) are named: not
the tray or the square that the instruction's second colour word names.
"""

from __future__ import annotations

import re

import torch

from uniact_adapt.sim.tasks.tabletop import COLOURS

PALETTE = list(COLOURS)
_CHROMATICITY = torch.tensor([COLOURS[name][:3] for name in PALETTE])
_CHROMATICITY = _CHROMATICITY / _CHROMATICITY.sum(dim=1, keepdim=True)
_COLOUR_WORD = re.compile(r"\b(" + "|".join(PALETTE) + r")\b")


def colours_at(images: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
    """(B, 3, S, S) uint8 images and (B, K, 2) image positions (x, y in -1..1) → (B, K) palette
    index of the pixel at each position."""
    size = images.shape[-1]
    columns, rows = ((positions + 1) / 2 * size - 0.5).round().long().clamp(0, size - 1).unbind(-1)
    pixels = images[torch.arange(len(images))[:, None], :, rows, columns].float()  # (B, K, 3)
    chromaticity = pixels / pixels.sum(dim=-1, keepdim=True).clamp(min=1.0)
    return ((chromaticity[:, :, None] - _CHROMATICITY) ** 2).sum(-1).argmin(-1)


def episode_object_colours(first_images: torch.Tensor, first_pixels: torch.Tensor, tcp_slots: int) -> torch.Tensor:
    """(E, 3, S, S) first frames and their (E, slots, 3) recorded pixels → (E, objects) palette
    index of each object slot, -1 where the slot is empty or outside the image."""
    objects = first_pixels[:, tcp_slots:]
    inside = (objects[..., 2] > 0.5) & (objects[..., :2].abs() <= 1.0).all(dim=-1)
    return colours_at(first_images, objects[..., :2]).masked_fill(~inside, -1)


def counterfactual_goals(instructions: list[str], colours: torch.Tensor, generator: torch.Generator) -> tuple[list[str], torch.Tensor]:
    """For each frame, its instruction with the first colour word (the named cube's) replaced by
    the colour of another cube in view that the instruction does not mention, and which object
    slot that cube is; slot 0 (the instruction unchanged) where no cube qualifies. `colours` is
    (B, objects) palette indices, -1 for frames that get no counterfactual."""
    draws = torch.rand(colours.shape, generator=generator)
    changed, slots = [], torch.zeros(len(instructions), dtype=torch.long)
    for row, text in enumerate(instructions):
        named = set(_COLOUR_WORD.findall(text))
        candidates = [k for k in range(1, colours.shape[1]) if colours[row, k] >= 0 and PALETTE[colours[row, k]] not in named]
        if not named or not candidates:
            changed.append(text)
            continue
        slot = candidates[int(draws[row, 0] * len(candidates))]
        changed.append(_COLOUR_WORD.sub(PALETTE[colours[row, slot]], text, count=1))
        slots[row] = slot
    return changed, slots
