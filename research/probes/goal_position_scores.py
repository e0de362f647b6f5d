"""The card's goal-position scores of a pretraining run's saved training state, mid-run.

    python research/probes/goal_position_scores.py --recipe configs/pretrain/experiments/uniact-mini-goal-warmup.yaml \\
        --state runs/pretrain/uniact-mini-goal-warmup/.state

A finished run's card has them (`goal_positions`); this reads them off a copy of the `.state`
folder taken at some step (it is rewritten every `checkpoint_every` steps), to follow the goal
term through a run: the goal MLP's mean error from hard u* on held-out frames, and how often it
lies nearer the named object than any other on held-out episodes' first frames. One line of JSON.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", type=Path, required=True, help="the run's recipe (it trains the goal term)")
    parser.add_argument("--state", type=Path, required=True, help="a saved training state folder (the run's .state, or a copy)")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    import torch

    from uniact_adapt.pretraining.config import load_pretrain_config
    from uniact_adapt.pretraining.trainer import build_model, goal_position_scores, prepare_domain
    from uniact_adapt.training.state import load_state_meta, restore_state

    config = load_pretrain_config(args.recipe)
    if config.goal_loss_weight == 0:
        raise SystemExit(f"{args.recipe}: the recipe does not train the goal-position term")
    meta = load_state_meta(args.state)
    if meta is None:
        raise SystemExit(f"{args.state}: no saved training state")
    domains = [prepare_domain(config, i, args.recipe, progress=False) for i in range(len(config.domains))]
    model = build_model(config, domains)
    # The trainer's own restore (the optimizer and generator are restored too, and unused here).
    restore_state(args.state, model, config.adamw(model.parameters()), torch.Generator())
    model.eval()
    scores = goal_position_scores(model, domains, config.model.image_size, config.validation_frames)
    print(json.dumps({"step": meta["step"], **{k: round(v, 4) if v is not None else None for k, v in scores.items()}}))


if __name__ == "__main__":
    main()
