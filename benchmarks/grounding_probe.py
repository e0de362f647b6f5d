"""Can the extractor learn which object the instruction names, from the first frame alone?

    python -m benchmarks.grounding_probe --readout codes --counterfactual 0.0 0.5 --results OUT.json --json

`benchmarks/results/grounding_probe.json` gathers the rows of nine such runs (each row holds its
command; one process per row at one thread, 6-8 min a row of 2000 steps).

At an episode's first frames the arm is at home and only the instruction says which cube the task
is about: there a head can follow "lift the red cube" only if u* already says where the red cube
is. This trains a fresh extractor trunk (no codebook, no heads) with a small MLP on its features
to predict the image position of the instruction's object (the first object slot of `collect`'s
`observation.pixels`), on the first `--early-frames` frames of the recipe's training episodes,
every domain and task, for `--steps` steps (seed 0). It reports, on the first frame of held-out
episodes (and of training ones, to tell learning from memorizing), the mean pixel error and how
often the guess lies nearer the named object than any other object in view (chance: 1/2 to 1/4).
One row per `--counterfactual` share: the share of training frames whose instruction names
another cube of the image instead (`pretraining/counterfactuals.py`; 0: the recorded ones alone).
`--readout codes` puts the codebook between the trunk and the MLP, as pretraining's goal term
does: the MLP reads u* (a Gumbel-softmax mixture while training, the hard code when scored).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "configs" / "pretrain" / "uniact-mini.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", type=Path, default=RECIPE)
    parser.add_argument(
        "--counterfactual",
        type=float,
        nargs="+",
        default=[0.0, 0.5],
        help="share of training rows given a counterfactual instruction (pretraining/counterfactuals.py)",
    )
    parser.add_argument(
        "--readout",
        choices=["features", "codes"],
        default="features",
        help="what the MLP reads: the trunk's features, or u* through the codebook (soft codes while "
        "training, at the recipe's temperature schedule; hard codes when scored), as pretraining's goal term",
    )
    parser.add_argument("--usage-weight", type=float, default=0.0, help="codes readout: the recipe's codebook usage term, this weight")
    parser.add_argument(
        "--straight-through",
        action="store_true",
        help="codes readout: train on the hard code (straight-through Gumbel) instead of the soft mixture",
    )
    parser.add_argument(
        "--temperature",
        type=float,
        nargs=2,
        metavar=("START", "END"),
        help="codes readout: the Gumbel-softmax temperature schedule (default: the recipe's)",
    )
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--early-frames", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "grounding_probe.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    import torch
    import torch.nn.functional as F
    from tqdm import tqdm

    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.extractors.codebook import CODE_DIM, TemperatureSchedule, codebook_usage_penalty
    from uniact_adapt.extractors.mini import MiniExtractor
    from uniact_adapt.pretraining.config import load_pretrain_config
    from uniact_adapt.pretraining.trainer import (
        _masked_position_loss,
        counterfactuals_in_place,
        goal_targets,
        nearer_the_named_object,
        prepare_domain,
    )
    from uniact_adapt.training.demos import split_episodes

    config = load_pretrain_config(args.recipe)
    # The goal term and its counterfactuals on: the domains then read the pixels and the cubes' colours.
    config = config.model_copy(update={"goal_loss_weight": 1.0, "goal_counterfactual_share": 1.0})
    domains = [prepare_domain(config, i, args.recipe, progress=False) for i in range(len(config.domains))]
    splits = [split_episodes(len(d.frames.episodes), config.held_out_fraction, config.seed) for d in domains]
    train_rows = [d.frames.first_frames(train, args.early_frames) for d, (train, _) in zip(domains, splits)]
    evaluated = {
        "held_out": [d.frames.first_frames(held_out) for d, (_, held_out) in zip(domains, splits)],
        "train": [d.frames.first_frames(train) for d, (train, _) in zip(domains, splits)],
    }

    rows = []
    for share in args.counterfactual:
        torch.manual_seed(args.seed)
        generator = torch.Generator().manual_seed(args.seed)
        extractor = MiniExtractor(config.model)
        trunk = [p for name, p in extractor.named_parameters() if not name.startswith("vision_backbone")]
        width = CODE_DIM if args.readout == "codes" else extractor.config.feature_dim
        guess_head = torch.nn.Sequential(torch.nn.Linear(width, 256), torch.nn.GELU(), torch.nn.Linear(256, 2))
        schedule = TemperatureSchedule(args.steps, *(args.temperature or (config.temperature_start, config.temperature_end)))

        def read(images, instructions, training: bool) -> tuple[torch.Tensor, torch.Tensor]:
            """The MLP's guess, and the usage term's value (0 where it does not apply)."""
            if args.readout == "features":
                return guess_head(extractor.features(images, instructions)), torch.zeros(())
            if not training:
                return guess_head(extractor(images, instructions, mode="hard").u), torch.zeros(())
            logits = extractor.codebook.pre_proj(extractor.features(images, instructions))
            weights = F.gumbel_softmax(logits, tau=schedule.temperature, hard=args.straight_through)
            return guess_head(weights @ extractor.codebook.embed.weight), codebook_usage_penalty(logits)

        optimizer = torch.optim.AdamW([*trunk, *guess_head.parameters()], lr=config.lr)
        started = time.perf_counter()
        for _ in tqdm(range(args.steps), desc=f"{args.readout}, counterfactual share {share}"):
            domain_index = int(torch.randint(len(domains), (1,), generator=generator))
            domain, candidates = domains[domain_index], train_rows[domain_index]
            index = candidates[torch.randint(len(candidates), (args.batch_size,), generator=generator).numpy()]
            pixels = domain.pixels[torch.as_tensor(index)]
            # Here the counterfactual takes the recorded instruction's place (pretraining adds it; its goal warm-up does this).
            instructions, slots = counterfactuals_in_place(domain, index, share, generator)
            guess, usage = read(domain.frames.images(index), instructions, training=True)
            loss = _masked_position_loss(guess, *goal_targets(pixels, domain.tcp_slots, None, slots)) + args.usage_weight * usage
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
        row = {
            "readout": args.readout,
            "usage_weight": args.usage_weight,
            "straight_through": args.straight_through,
            "temperature": [schedule.start, schedule.end],
            "counterfactual": share,
            "steps": args.steps,
            "seconds": round(time.perf_counter() - started, 1),
        }
        with torch.no_grad():
            for split, indices in evaluated.items():
                errors, nearer = [], []
                for domain, index in zip(domains, indices):
                    pixels = domain.pixels[torch.as_tensor(index)]
                    guess = read(domain.frames.images(index), domain.frames.instructions_of(index), training=False)[0]
                    wanted, mask = goal_targets(pixels, domain.tcp_slots, None)
                    errors.append(((guess - wanted).norm(dim=-1) * config.model.image_size / 2)[mask].numpy())
                    nearer.append(nearer_the_named_object(guess, pixels, domain.tcp_slots).numpy())
                row[split] = {
                    "first_frames": int(sum(len(i) for i in indices)),
                    "error_px": round(float(np.concatenate(errors).mean()), 2),
                    "nearer_named": round(float(np.concatenate(nearer).mean()), 3),
                }
        print(json.dumps(row))
        rows.append(row)
    if args.json:
        write_text_atomic(
            args.results,
            json.dumps(
                {"recipe": str(args.recipe.relative_to(ROOT)), "early_frames": args.early_frames, "seed": args.seed, "rows": rows}, indent=2
            )
            + "\n",
        )


if __name__ == "__main__":
    main()
