"""Probe: the time and page faults of one trained-backbone training step, with glibc's default
malloc thresholds and with `retain_freed_memory` (training/memory.py).

A copy of the embedded uniact-mini vision backbone, a batch of 32 samples of two 128² views (random
pixels), the default crops (80-100% of the image) and colour jitter, fused AdamW: what `train`
runs per step with head.yaml's `vision_backbone: trained`, less the head. Run each way in its own
process, alternating, on an idle machine:

    for i in 1 2; do python research/probes/backbone_step_faults.py; python research/probes/backbone_step_faults.py --retain; done

research/log.md (2026-12-24, afternoon) quotes what this gave.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import resource
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--retain", action="store_true", help="call retain_freed_memory first")
    parser.add_argument("--steps", type=int, default=40)
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    import torch

    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.training.augment import augment_views
    from uniact_adapt.training.memory import retain_freed_memory
    from uniact_adapt.training.trainer import TRAINED_BACKBONE_MLP

    if args.retain:
        retain_freed_memory()
    backbone = copy.deepcopy(load_extractor("uniact-mini").vision_backbone).train()
    generator = torch.Generator().manual_seed(0)
    views = torch.randint(0, 255, (TRAINED_BACKBONE_MLP["batch_size"], 2, 3, 128, 128), dtype=torch.uint8, generator=generator)
    optimizer = torch.optim.AdamW(backbone.parameters(), 1e-4, fused=True)

    def step() -> None:
        tokens = backbone(augment_views(views, generator, TRAINED_BACKBONE_MLP["crop_area"])).tokens
        optimizer.zero_grad()
        tokens.square().mean().backward()
        optimizer.step()

    for _ in range(6):  # until the heap has grown to what a step needs
        step()
    before, started = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    for _ in range(args.steps):
        step()
    seconds, after = time.perf_counter() - started, resource.getrusage(resource.RUSAGE_SELF)
    print(
        json.dumps(
            {
                "retain_freed_memory": args.retain,
                "step_ms": round(1000 * seconds / args.steps, 1),
                "page_faults_per_step": (after.ru_minflt - before.ru_minflt) // args.steps,
                "system_seconds": round(after.ru_stime - before.ru_stime, 2),
                "threads": torch.get_num_threads(),
            }
        )
    )


if __name__ == "__main__":
    main()
