"""Head refinement: an optional last phase of pretraining (recipe `head_refinement`; not in the paper).

During pretraining a head learns from soft codes (Gumbel-softmax) of augmented images and sees
its domain's frames about once, while a policy runs it on hard codes of plain images. This phase
freezes the extractor (codebook and vision backbone too), computes once what each head reads at
run time on its domain's frames (hard u*, backbone tokens of the unaugmented views) and trains
every head further on them, with the pretraining proprio noise: the cheap steps a new robot's
head gets on cached features (`uniact-adapt train`), for the pretraining heads.

Each refined head is kept in the run's state folder as soon as it is done, so a resumed run
refines only the heads still missing; the heads as pretraining left them are kept beside them.
The settings they were refined with are kept too: a finished run resumed with other settings
refines every head afresh, with no pretraining step run again.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from uniact_adapt.config import write_text_atomic
from uniact_adapt.heads.checkpoint import list_heads, load_head, save_head
from uniact_adapt.heads.loss import head_loss
from uniact_adapt.pretraining.config import HeadRefinement
from uniact_adapt.training.feature_cache import vision_mode

if TYPE_CHECKING:
    from uniact_adapt.extractors.base import Extractor
    from uniact_adapt.pretraining.trainer import Domain, PretrainModel

REFINED_DIR = "refined_heads"  # in the run's state folder: heads refined so far
UNREFINED_DIR = "unrefined_heads"  # in the run's state folder: the heads before refinement, for comparison
SETTINGS_FILE = "refinement.json"  # in REFINED_DIR: the settings its heads were refined with
FEATURE_BATCH = 256


class HeadInputs:
    """What a head reads at run time, for every frame of a domain: hard u* and its backbone tokens
    (each view's mean where the head pools by mean; every token where it pools a grid)."""

    def __init__(self, extractor: Extractor, domain: Domain, frames: np.ndarray, progress=None):
        pooled = vision_mode(domain.head_config) == "pooled"
        device = next(extractor.parameters()).device
        u, vision = [], []
        with torch.no_grad():
            for start in range(0, len(frames), FEATURE_BATCH):
                index = frames[start : start + FEATURE_BATCH]
                views = domain.frames.views(index).to(device)
                u.append(extractor(views[:, 0], domain.frames.instructions_of(index), mode="hard").u.float().cpu())
                tokens = extractor.encode_views(views).tokens.float()
                vision.append((tokens.mean(dim=2, keepdim=True) if pooled else tokens).cpu())
                if progress is not None:
                    progress(len(index))
        self.frames = torch.as_tensor(frames)
        self.u, self.vision = (torch.cat(u), torch.cat(vision)) if u else (None, None)  # None: no frames

    def loss(self, head: torch.nn.Module, domain: Domain, rows: torch.Tensor, proprio_offset: torch.Tensor | None = None) -> torch.Tensor:
        """The head's loss on the frames at positions `rows` of this set."""
        frames = self.frames[rows]
        proprio = None
        if domain.proprio is not None:
            proprio = domain.proprio[frames] if proprio_offset is None else domain.proprio[frames] + proprio_offset
        output = head(self.vision[rows], self.u[rows], proprio)
        return head_loss(output, domain.targets[frames], domain.past_end[frames], domain.head_config).total


def domain_inputs(extractor: Extractor, domain: Domain, progress: bool = True) -> dict[str, HeadInputs]:
    """What the domain's head reads at run time on its training and its held-out frames."""
    from tqdm.auto import tqdm

    with tqdm(
        total=len(domain.train_frames) + len(domain.held_out_frames),
        desc=f"refinement inputs {domain.name}",
        unit="frame",
        disable=not progress,
    ) as bar:
        return {
            "train": HeadInputs(extractor, domain, domain.train_frames, bar.update),
            "validation": HeadInputs(extractor, domain, domain.held_out_frames, bar.update),
        }


def domain_seed(seed: int, position: int) -> int:
    """The seed of the refinement of the recipe's `position`-th domain."""
    return seed + 1 + position


@torch.no_grad()
def mean_loss(head: torch.nn.Module, domain: Domain, inputs: HeadInputs) -> float | None:
    if len(inputs.frames) == 0:
        return None
    was_training = head.training
    head.eval()
    total = sum(float(inputs.loss(head, domain, rows)) * len(rows) for rows in torch.arange(len(inputs.frames)).split(FEATURE_BATCH))
    head.train(was_training)
    return total / len(inputs.frames)


def refine_heads(
    model: PretrainModel, domains: list[Domain], settings: HeadRefinement, seed: int, state_folder: Path, metadata_of, progress: bool = True
) -> dict:
    """Refine every domain's head of `model` in place (extractor frozen); returns the card's
    section: per domain the loss on training and on held-out frames (hard codes, as
    `validation_loss` scores them) before and after."""
    refined_dir, unrefined_dir = Path(state_folder) / REFINED_DIR, Path(state_folder) / UNREFINED_DIR
    wanted = settings.model_dump(mode="json")
    recorded = refined_dir / SETTINGS_FILE
    if refined_dir.exists() and (not recorded.is_file() or json.loads(recorded.read_text()) != wanted):
        shutil.rmtree(refined_dir)  # refined with other settings: start again from the unrefined heads
    refined_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(recorded, json.dumps(wanted, indent=2) + "\n")
    done = set(list_heads(refined_dir))
    started = time.perf_counter()
    report = {}
    model.extractor.eval()
    for position, domain in enumerate(domains):
        head = model.heads[domain.name]
        if domain.name not in list_heads(unrefined_dir):
            save_head(unrefined_dir, domain.name, head, metadata_of(domain, head))
        inputs = domain_inputs(model.extractor, domain, progress)
        unrefined = load_head(unrefined_dir, domain.name).head
        if domain.name in done:
            head.load_state_dict(load_head(refined_dir, domain.name).head.state_dict())
        else:
            refine_head(head, domain, inputs["train"], settings, domain_seed(seed, position), progress)
            save_head(refined_dir, domain.name, head, metadata_of(domain, head))
        report[domain.name] = {
            f"{split}_{when}": mean_loss(which, domain, inputs[split])
            for split in inputs
            for when, which in (("before", unrefined), ("after", head))
        }
    return {**wanted, "seconds": round(time.perf_counter() - started, 1), "loss": report}


def refine_head(
    head: torch.nn.Module, domain: Domain, inputs: HeadInputs, settings: HeadRefinement, seed: int, progress: bool = True
) -> None:
    """Train `head` in place for `settings.steps` on `inputs` (the domain's training frames)."""
    from tqdm.auto import tqdm

    generator = torch.Generator().manual_seed(seed)
    optimizer = settings.adamw(head.parameters())
    head.train()
    for _ in tqdm(range(settings.steps), desc=f"refining {domain.name}", unit="step", disable=not progress):
        rows = torch.randint(len(inputs.frames), (settings.batch_size,), generator=generator)
        offset = (
            None
            if domain.proprio_noise is None
            else torch.randn(settings.batch_size, domain.proprio_dim, generator=generator) * domain.proprio_noise
        )
        loss = inputs.loss(head, domain, rows, offset)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(head.parameters(), settings.grad_clip)
        optimizer.step()
    head.eval()
