"""ACT head training speed on a CPU, for a grid of sizes (issue 7's budget).

    .venv/bin/python -m benchmarks.act_speed --json      # writes benchmarks/results/act_speed.json
    .venv/bin/python -m benchmarks.act_speed --size d128-h4-L2+1-ff512 --batch-sizes 32 --results /tmp/act.json

Times the trainer's head step (forward, masked Huber loss, backward, gradient clipping, AdamW) of
the ACT head that `new-robot airbot_bimanual --interface bimanual_abs_joint --head act` scaffolds
(its cameras, chunk length, 14-d proprio and 14-d actions), with only the `act:` sizes changed,
on random inputs shaped like the feature cache's: per view `--tokens-per-view` vision tokens of
width 512 (9 for uniact-mini's 96² input), u* of 128.

For each size and batch it reports the median wall time of a step at `--threads` threads, the
median time of one 512×512 float32 matmul run right after each step (`reference_ms`), and the
median ratio of the two: other load on the machine inflates both, so the ratio shows how sizes
compare, and ratio × an idle machine's reference_ms estimates that machine's step.
`cpu_ms_one_thread` is the CPU time of a step on one thread, which other load inflates little: an
idle machine's wall time of a step is at most about that. The load average and this process's
nice value are recorded with the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

from uniact_adapt.config import parse_model, write_text_atomic
from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.codebook import CODE_DIM
from uniact_adapt.extractors.vision_backbone import BACKBONE_DIM
from uniact_adapt.heads.checkpoint import build_head
from uniact_adapt.heads.config import ACTHeadConfig, HeadConfig
from uniact_adapt.heads.loss import head_loss
from uniact_adapt.scaffold import new_robot
from uniact_adapt.training.trainer import TrainConfig
from uniact_adapt.workspace import load_workspace

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "benchmarks" / "results" / "act_speed.json"
ROBOT, INTERFACE = "airbot_bimanual", "bimanual_abs_joint"
# d_model, heads, encoder + decoder layers, feedforward: the paper's size first, then smaller ones.
DEFAULT_SIZES = ("d512-h8-L4+2-ff2048", "d256-h8-L4+2-ff1024", "d256-h8-L2+1-ff1024", "d128-h4-L4+2-ff512", "d128-h4-L2+1-ff512")
SIZE_PATTERN = re.compile(r"d(\d+)-h(\d+)-L(\d+)\+(\d+)-ff(\d+)")
REFERENCE_SIZE = 512


def parse_size(text: str) -> ACTHeadConfig:
    match = SIZE_PATTERN.fullmatch(text)
    if match is None:
        raise UniactError(f"--size {text!r}: expected dD-hH-LE+D-ffF, e.g. d256-h8-L4+2-ff1024")
    fields = ("d_model", "n_heads", "encoder_layers", "decoder_layers", "feedforward")
    return parse_model(ACTHeadConfig, dict(zip(fields, map(int, match.groups()))), f"--size {text}")


def scaffolded_head() -> tuple[HeadConfig, int, int]:
    """The bimanual workspace's head config, action size and proprio size (what `collect` records as state)."""
    with tempfile.TemporaryDirectory() as folder:
        workspace = load_workspace(new_robot(ROBOT, interface=INTERFACE, head="act", out=Path(folder) / ROBOT))
    proprio_dim = sum(len(arm.joints) + (arm.gripper is not None) for arm in workspace.robot.arms)
    return workspace.head, workspace.interface().action_dim, proprio_dim


def reference_ms(repeats: int) -> float:
    """Median wall time of one 512×512 float32 matmul: how fast this machine runs right now."""
    a, b = torch.randn(REFERENCE_SIZE, REFERENCE_SIZE), torch.randn(REFERENCE_SIZE, REFERENCE_SIZE)
    a @ b
    seconds = []
    for _ in range(repeats):
        started = time.perf_counter()
        a @ b
        seconds.append(time.perf_counter() - started)
    return statistics.median(seconds) * 1000


def time_steps(
    head_config: HeadConfig, action_dim: int, proprio_dim: int, batch: int, tokens_per_view: int, seconds_budget: float, min_steps: int
) -> dict:
    torch.manual_seed(0)
    head = build_head(head_config, action_dim, proprio_dim).train()
    train = TrainConfig.defaults_for(head_config)
    optimizer = torch.optim.AdamW(head.parameters(), lr=train.lr, betas=train.betas)
    views, chunk = len(head_config.backbone_cameras), head_config.chunk_length
    vision = torch.randn(batch, views, tokens_per_view, BACKBONE_DIM)
    u, proprio = torch.randn(batch, CODE_DIM), torch.randn(batch, proprio_dim)
    targets, past_end = torch.randn(batch, chunk, action_dim), torch.zeros(batch, chunk, dtype=torch.bool)

    def step() -> None:
        loss = head_loss(head(vision, u, proprio, targets, past_end), targets, past_end, head_config).total
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(head.parameters(), train.grad_clip)
        optimizer.step()

    step()  # warm-up: allocations, AdamW state
    # The reference runs right after each step, so that both see the same load.
    steps_ms, references_ms, budget_start = [], [], time.perf_counter()
    while len(steps_ms) < min_steps or time.perf_counter() - budget_start < seconds_budget:
        started = time.perf_counter()
        step()
        steps_ms.append((time.perf_counter() - started) * 1000)
        references_ms.append(reference_ms(repeats=5))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    cpu_seconds = []
    for _ in range(2):
        started = time.process_time()
        step()
        cpu_seconds.append(time.process_time() - started)
    torch.set_num_threads(threads)
    cpu_ms = min(cpu_seconds) * 1000
    return {
        "batch_size": batch,
        "step_ms": round(statistics.median(steps_ms), 1),
        "steps_timed": len(steps_ms),
        "reference_ms": round(statistics.median(references_ms), 2),
        "step_in_reference_matmuls": round(statistics.median(s / r for s, r in zip(steps_ms, references_ms)), 1),
        "cpu_ms_one_thread": round(cpu_ms, 1),
        # An idle machine runs a step on one thread in about its CPU time, and a second thread only
        # helps: an upper bound of the idle wall time of training.
        "minutes_per_1000_steps_one_thread": round(cpu_ms / 60, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--size",
        action="append",
        dest="sizes",
        metavar="dD-hH-LE+D-ffF",
        help=f"an ACT size to time; repeat for several (default: {', '.join(DEFAULT_SIZES)})",
    )
    parser.add_argument("--batch-sizes", default="64,32", help="comma-separated")
    parser.add_argument("--tokens-per-view", type=int, default=9, help="vision tokens per view (uniact-mini at 96²: 9)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads for the timed steps")
    parser.add_argument("--seconds", type=float, default=15.0, help="time budget of the timed steps of one size and batch")
    parser.add_argument("--min-steps", type=int, default=2, help="timed steps even past the budget")
    parser.add_argument("--results", type=Path, default=RESULT, help="where the result JSON goes")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    args = parser.parse_args()

    sizes = args.sizes or list(DEFAULT_SIZES)
    batches = [int(b) for b in args.batch_sizes.split(",") if b.strip()]
    torch.set_num_threads(args.threads)
    head, action_dim, proprio_dim = scaffolded_head()
    load_before = os.getloadavg()
    measured = []
    for size in sizes:
        config = head.model_copy(update={"act": parse_size(size)})
        parameters = sum(p.numel() for p in build_head(config, action_dim, proprio_dim).parameters())
        for batch in batches:
            numbers = time_steps(config, action_dim, proprio_dim, batch, args.tokens_per_view, args.seconds, args.min_steps)
            measured.append({"size": size, "parameters": parameters, **numbers})
            if not args.json:
                print(
                    f"{size:<22} {parameters / 1e6:5.2f}M  batch {batch:>3}: {numbers['step_ms']:8.1f} ms/step "
                    f"= {numbers['step_in_reference_matmuls']:6.1f} reference matmuls; one thread {numbers['cpu_ms_one_thread']:8.1f} ms CPU",
                    flush=True,
                )
    load_after = os.getloadavg()
    cpus = os.cpu_count()
    result = {
        "workspace": f"new-robot {ROBOT} --interface {INTERFACE} --head act",
        "inputs": {
            "views": len(head.backbone_cameras),
            "tokens_per_view": args.tokens_per_view,
            "token_width": BACKBONE_DIM,
            "u_dim": CODE_DIM,
            "proprio_dim": proprio_dim,
            "action_dim": action_dim,
            "chunk_length": head.chunk_length,
        },
        "measurements": measured,
        "machine": {
            "cpus": cpus,
            "torch_threads": args.threads,
            "nice": os.nice(0),
            "platform": platform.platform(),
            "python": sys.version.split()[0],
            "torch": torch.__version__,
            "load_average_before": [round(x, 2) for x in load_before],
            "load_average_after": [round(x, 2) for x in load_after],
        },
        "caveat": (
            "other load was running (load average above half the CPUs): wall times and their reference ratios "
            "are inflated and noisy; cpu_ms_one_thread is the steadiest number"
        )
        if max(load_before[0], load_after[0]) > cpus / 2
        else "the machine was close to idle",
        "command": "python -m benchmarks.act_speed " + " ".join(sys.argv[1:]),
    }
    write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    if args.json:
        print(json.dumps(result))


if __name__ == "__main__":
    main()
