"""Time and peak memory of loading a dataset's camera images for a trained backbone (`load_views`),
as research/log.md and docs/results.md report them for `make demo`'s 200 demos (2026-12-24).

    python research/probes/load_views.py runs/demo/airbot runs/demo/airbot/demos
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

from uniact_adapt.training.demos import load_views, open_demos
from uniact_adapt.workspace import load_workspace


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspace", type=Path)
    parser.add_argument("dataset", type=Path)
    args = parser.parse_args()
    workspace = load_workspace(args.workspace)
    demos = open_demos(args.dataset, workspace)
    started = time.perf_counter()
    views = load_views(demos, workspace.head.backbone_cameras)
    seconds = time.perf_counter() - started
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kilobytes on Linux
    print(f"{tuple(views.shape)} uint8 ({views.numel() / 1e9:.2f} GB) in {seconds:.1f} s; process peak {peak_gb:.1f} GB")


if __name__ == "__main__":
    main()
