"""Head-adaptation speed and memory on this machine (issue: `train` and `eval`).

Measures, on AIRBOT stack_cube demos (collected here if missing):
- train_seconds_10k: the paper's MLP head (`new-robot --mlp-recipe paper`, the head the paper's
  "1 h on 4 A100s" trained), 10K steps x batch 128, from cached features (`uniact-adapt train`);
- speedup_vs_uncached: the same step with the extractor and vision backbone run on the batch's
  images every step (what training without the cache costs), timed over a few steps and
  extrapolated to 10K;
- cache_frames_per_second: building the feature cache of the demos;
- latency_ms: policy latency per control step in closed loop (`uniact-adapt eval`);
- peak resident memory of `train` and `eval` (their own processes) and the cache size on disk.

    python -m benchmarks.head_training --json      # writes benchmarks/results/head_training.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "uniact_adapt_cli.main"]


def run_measured(args: list[str], env: dict) -> tuple[dict, float, float]:
    """Run a CLI command with --json under /usr/bin/time; returns its JSON, wall seconds and its peak RSS in GB."""
    with tempfile.NamedTemporaryFile(suffix=".rss") as rss:
        started = time.perf_counter()
        result = subprocess.run(
            ["/usr/bin/time", "-f", "%M", "-o", rss.name, *CLI, *args, "--json"], env=env, capture_output=True, text=True
        )
        seconds = time.perf_counter() - started
        if result.returncode != 0:
            raise SystemExit(f"{' '.join(args[:2])} failed: {result.stderr.strip().splitlines()[-1]}")
        peak_kb = int(Path(rss.name).read_text().split()[-1])
    return json.loads(result.stdout.strip().splitlines()[-1]), seconds, peak_kb / 1e6


def uncached_step_seconds(workspace, dataset: Path, extractor_name: str, steps: int = 10, batch: int = 128) -> float:
    """Seconds per training step when the extractor and backbone run on the batch every step."""
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.heads.checkpoint import build_head
    from uniact_adapt.heads.loss import head_loss
    from uniact_adapt.training.demos import action_chunks, load_views, open_demos

    demos = open_demos(dataset, workspace)
    extractor = load_extractor(extractor_name)
    views = load_views(demos, workspace.head.backbone_cameras)
    primary = views[:, workspace.head.backbone_cameras.index(workspace.head.extractor_camera)]
    targets, past_end = (torch.as_tensor(x) for x in action_chunks(demos.actions, demos.episode_index, workspace.head.chunk_length))
    head = build_head(workspace.head, demos.actions.shape[1])
    optimizer = torch.optim.AdamW(head.parameters(), lr=3e-4, betas=(0.9, 0.95))
    generator = torch.Generator().manual_seed(0)
    timings = []
    for step in range(steps + 1):
        index = torch.randint(len(views), (batch,), generator=generator)
        started = time.perf_counter()
        with torch.no_grad():
            u = extractor(primary[index], [demos.instructions[i] for i in index.tolist()], mode="hard").u
            tokens = extractor.encode_views(views[index]).tokens.mean(dim=2, keepdim=True)
        output = head(tokens, u, None, targets[index].float(), past_end[index])
        loss = head_loss(output, targets[index].float(), past_end[index], workspace.head).total
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step:  # the first step warms up the kernels
            timings.append(time.perf_counter() - started)
    return sum(timings) / len(timings)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-head-training")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--extractor", default=None, help="default: uniact-mini if shipped, else uniact-mini-random (same architecture)")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "head_training.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    from benchmarks.benchmark_setup import repo_relative
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.extractors.registry import EMBEDDED_WEIGHTS
    from uniact_adapt.scaffold import new_robot
    from uniact_adapt.workspace import ROBOT_FILE, load_workspace

    extractor = args.extractor or ("uniact-mini" if EMBEDDED_WEIGHTS.is_file() else "uniact-mini-random")
    folder = args.work / "airbot"
    if not (folder / ROBOT_FILE).is_file():
        new_robot("airbot", mlp_recipe="paper", out=folder)
    workspace = load_workspace(folder)
    dataset = folder / "demos"
    collect(
        workspace,
        dataset,
        CollectConfig(episodes=args.episodes, workers=2, cameras=["primary"]),
        resume=dataset.exists(),
        progress=not args.json,
    )

    cache = Path(tempfile.mkdtemp(prefix="feature-cache-", dir=args.work))
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "UNIACT_ADAPT_CACHE": str(cache)}
    common = [str(folder), "--dataset", str(dataset), "--extractor", extractor]
    first, _, _ = run_measured(["train", *common, "--steps", "1", "--out", str(args.work / "heads-cache")], env)
    trained, _, train_peak_gb = run_measured(
        ["train", *common, "--steps", "10000", "--out", str(args.work / f"heads-{time.time_ns()}")], env
    )
    head_folder = trained["head_folder"]
    evaluated, _, eval_peak_gb = run_measured(["eval", str(folder), "--head", head_folder, "--episodes", "5"], env)
    uncached = uncached_step_seconds(workspace, dataset, extractor)
    result = repo_relative(
        {
            "machine": f"{os.cpu_count()} CPU cores, torch {torch.__version__}",
            "extractor": extractor,
            "frames": trained["frames"],
            "train_seconds_10k": trained["train_seconds"],
            "uncached_seconds_per_step": round(uncached, 4),
            "uncached_seconds_10k_extrapolated": round(uncached * 10_000, 1),
            "speedup_vs_uncached": round(uncached * 10_000 / trained["train_seconds"], 1),
            "cache_seconds": first["cache_seconds"],
            "cache_frames_per_second": round(first["frames"] / first["cache_seconds"], 1),
            "cache_megabytes": round(sum(p.stat().st_size for p in cache.iterdir()) / 1e6, 2),
            "latency_ms": evaluated["latency_ms"],
            "train_peak_rss_gb": round(train_peak_gb, 2),
            "eval_peak_rss_gb": round(eval_peak_gb, 2),
            "commands": [
                f"uniact-adapt train {folder} --dataset {dataset} --extractor {extractor} --steps 10000",
                f"uniact-adapt eval {folder} --head {head_folder} --episodes 5",
            ],
        },
        ROOT,
    )
    write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
