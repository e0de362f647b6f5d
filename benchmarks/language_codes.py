"""Does u* depend on the instruction? The hard codes of pretraining `lift` frames, as recorded and with the colour swapped.

    python -m benchmarks.language_codes --checkpoint runs/pretrain/uniact-mini --json   # the shipped run → benchmarks/results/language_codes.json
    python -m benchmarks.language_codes --results OUT.json        # the embedded weights alone (no goal MLP to read)
    python -m benchmarks.language_codes --checkpoint RUN --results OUT.json   # a pretraining run of your own

A head reads u*, the vision tokens and perhaps proprio; only u* depends on the instruction, so a
head can follow "lift the red cube" only where u* changes with it. For every domain of the
pretraining recipe this takes `--frames` frames (seed 0) of its `lift` dataset (two cubes, the
instruction names one), codes each with its own instruction and with the colour replaced by the
next one of the tabletop palette, and reports how often the code changes, and how many distinct
codes the recorded instructions use. It says whether the instruction reaches u*, not whether what
reaches it is the named cube's place: the language test of `benchmarks/transfer.py` measures that.

For a run trained with the goal-position term (`--checkpoint RUN`, its saved training state holds
the goal MLP), it also reports where that MLP, reading hard u*, puts the instruction's object: how
often nearer the named cube than the other one, on the sampled frames (most of them training
frames) and on the first frame of every episode (the arm at home, where choosing is all there is).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "configs" / "pretrain" / "uniact-mini.yaml"
INSTRUCTION = re.compile(r"lift the (\w+) cube")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, help="a `pretrain` run folder (default: the shipped uniact-mini)")
    parser.add_argument("--recipe", type=Path, default=RECIPE, help="the recipe whose lift datasets and frame stores are read")
    parser.add_argument("--frames", type=int, default=256, help="frames per domain")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "language_codes.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    import torch

    from benchmarks.feature_probe import display_path
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.data.recording import TCP_SLOT
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.pretraining.config import load_pretrain_config
    from uniact_adapt.pretraining.frames import open_frame_store, read_frame_vectors
    from uniact_adapt.pretraining.trainer import STATE_DIR, goal_mlp, nearer_the_named_object
    from uniact_adapt.sim.tasks.tabletop import COLOURS
    from uniact_adapt.training.state import load_state_meta

    palette = sorted(COLOURS)

    def swapped(instruction: str) -> str:
        colour = INSTRUCTION.fullmatch(instruction).group(1)
        return f"lift the {palette[(palette.index(colour) + 1) % len(palette)]} cube"

    recipe = load_pretrain_config(args.recipe)
    extractor = load_extractor("uniact-mini", checkpoint=args.checkpoint).eval()
    goal = None
    meta = load_state_meta(args.checkpoint / STATE_DIR) if args.checkpoint else None
    if meta is not None:
        from safetensors.torch import load_file

        tensors = load_file(args.checkpoint / STATE_DIR / meta["tensors"])
        weights = {k.removeprefix("model.goal_head."): v for k, v in tensors.items() if k.startswith("model.goal_head.")}
        if weights:
            goal = goal_mlp()
            goal.load_state_dict(weights)
            goal.eval()

    def named_cube_nearer(u, pixels: np.ndarray, tcp_slots: int) -> float:
        """How often the goal MLP's guess from u* lies nearer the named cube (first object slot) than the other."""
        slots = torch.as_tensor(pixels, dtype=torch.float32).view(len(pixels), -1, 3)
        return round(float(nearer_the_named_object(goal(u), slots, tcp_slots).float().mean()), 4)

    rng = np.random.default_rng(0)
    domains = {}
    for domain in recipe.domains:
        lift = [d for d in domain.datasets if json.loads((d / "meta" / "uniact.json").read_text()).get("task") == "lift"]
        if not lift:
            continue
        store = open_frame_store(
            lift[0], recipe.frame_dir, extractor.config.image_size, domain.camera_key, domain.action_key, progress=not args.json
        )
        index = np.sort(rng.choice(store.num_frames, min(args.frames, store.num_frames), replace=False))
        images = torch.from_numpy(np.ascontiguousarray(store.frames[index]))
        recorded = [store.instructions[i] for i in store.instruction_index[index]]
        with torch.no_grad():
            universal = extractor(images, recorded)
            codes = universal.code_index
            other = extractor(images, [swapped(text) for text in recorded]).code_index
            row = {
                "dataset": display_path(lift[0]),
                "frames": len(index),
                "codes_used": len(set(codes.tolist())),
                "changed_by_colour_swap": round(float((codes != other).float().mean()), 4),
            }
            if goal is not None:
                pixels, names = read_frame_vectors(lift[0], domain.pixels_key)
                tcp_slots = sum(name.endswith(f"{TCP_SLOT}.x") for name in names)
                first = np.unique(store.episode_index, return_index=True)[1]
                firsts = extractor(
                    torch.from_numpy(np.ascontiguousarray(store.frames[first])),
                    [store.instructions[i] for i in store.instruction_index[first]],
                )
                row["goal_nearer_named_cube"] = {
                    "sampled_frames": named_cube_nearer(universal.u, pixels[index], tcp_slots),
                    "first_frames": named_cube_nearer(firsts.u, pixels[first], tcp_slots),
                    "episodes": len(first),
                }
        domains[domain.name] = row
    changed = [d["changed_by_colour_swap"] for d in domains.values()]
    nearer = [d["goal_nearer_named_cube"]["first_frames"] for d in domains.values() if "goal_nearer_named_cube" in d]
    result = {
        "extractor": "uniact-mini" if args.checkpoint is None else f"uniact-mini@{display_path(args.checkpoint)}",
        "weights_sha256": extractor.identity().weights_sha256,
        "changed_by_colour_swap": {"min": min(changed), "max": max(changed), "mean": round(float(np.mean(changed)), 4)},
        "goal_nearer_named_cube_first_frames": {"mean": round(float(np.mean(nearer)), 4), "chance": 0.5} if nearer else None,
        "domains": domains,
        "command": " ".join(["python -m benchmarks.language_codes", *sys.argv[1:]]),
    }
    args.results.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    if args.json:
        print(json.dumps(result))
    else:
        for name, row in domains.items():
            near = row.get("goal_nearer_named_cube")
            print(
                f"{name}: {row['codes_used']} codes, colour swap changes {row['changed_by_colour_swap']:.0%} of codes"
                + (
                    f"; goal nearer the named cube on {near['sampled_frames']:.0%} of frames, {near['first_frames']:.0%} of first frames"
                    if near
                    else ""
                )
            )
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
