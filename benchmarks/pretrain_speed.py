"""Pretraining speed of the shipped uniact-mini recipe on this machine (issue 5's budget).

    .venv/bin/python benchmarks/pretrain_speed.py --json      # writes benchmarks/results/pretrain_speed.json

Runs the trainer's own step (`pretraining.trainer.training_step`: domain draw, frame-store
gather, augmentation, soft-mode extractor + backbone + that domain's MLP head, Huber loss,
AdamW, clipping) on synthetic frame stores shaped like the recipe's domains (action sizes from
the robot templates, frames at the model's input size, memory-mapped from disk like real ones),
and reports:
- ms per training step at the recipe's batch size (median and best of `--steps` timed steps)
  and the projected training wall time of the recipe: steps × median + its validation passes;
  also the CPU time of a step on one thread and what the recipe's steps cost in core-hours, a
  measure of the work that other load on the machine does not inflate;
- policy latency per control step: extractor (hard code) + backbone + head at batch 1, from a
  camera image at the templates' 128² resolution (the instruction embedding is cached, as in a
  control loop), on one thread;
- peak resident memory of this process, and the frame stores' size on disk for the recipe's
  200K frames (memory-mapped: the page cache holds what fits).
Other load on this shared machine inflates wall times: the load average is recorded with them,
and the best step shows what an idle machine gives. OpenMP spins briefly, as in `pretrain`.
"""

from __future__ import annotations

import os

# What `uniact-adapt pretrain` sets (cli/pretrain_commands.py), before torch loads OpenMP.
os.environ.setdefault("GOMP_SPINCOUNT", "20000")

import argparse
import json
import platform
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from uniact_adapt.config import write_text_atomic
from uniact_adapt.interfaces import RobotInterface
from uniact_adapt.pretraining.config import PretrainConfig, load_pretrain_config
from uniact_adapt.pretraining.frames import DomainFrames, FrameStore
from uniact_adapt.pretraining.trainer import build_domain, build_model, training_step, validation_loss
from uniact_adapt.robot.templates import load_template

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "configs" / "pretrain" / "uniact-mini.yaml"
RESULT = ROOT / "benchmarks" / "results" / "pretrain_speed.json"
RECIPE_FRAMES = 200_000  # the target data size
CAMERA_SIZE = 128  # the robot templates' camera resolution
EPISODE_LENGTH = 150
INSTRUCTIONS = ["lift the red cube", "push the blue cube to the green square", "put the yellow cube in the tray",
                "stack the red cube on the blue cube"]


def synthetic_frames(folder: Path, config: PretrainConfig, action_names: list[str], frames: int, seed: int) -> DomainFrames:
    """A memory-mapped frame store of random frames and smooth actions, shaped like a real one."""
    rng = np.random.default_rng(seed)
    size = config.model.image_size
    images = np.lib.format.open_memmap(folder / f"frames-{seed}.npy", mode="w+", dtype=np.uint8, shape=(frames, 3, size, size))
    images[:] = rng.integers(0, 256, images.shape, dtype=np.uint8)
    images.flush()
    episode = np.arange(frames) // EPISODE_LENGTH
    actions = np.sin(np.arange(frames)[:, None] / 10.0 + np.arange(len(action_names)))
    actions[:, -1] = (np.arange(frames) % EPISODE_LENGTH) < EPISODE_LENGTH // 2
    store = FrameStore(folder=folder, frames=np.load(folder / f"frames-{seed}.npy", mmap_mode="r"), actions=actions,
                       episode_index=episode, instruction_index=episode % len(INSTRUCTIONS), instructions=INSTRUCTIONS,
                       action_names=action_names, dataset_fingerprint="synthetic")
    return DomainFrames.join([store])


def time_training(config: PretrainConfig, folder: Path, frames_per_domain: int, steps: int, warmup: int, cpu_steps: int):
    """Numbers of the recipe's training step, and the model and a domain it trained (for the policy timing)."""
    from accelerate import Accelerator

    accelerator = Accelerator(cpu=True)
    domains = []
    for position, domain in enumerate(config.domains):
        names = RobotInterface(domain.interface, load_template(domain.arm)[0]).action_names
        domains.append(build_domain(config, domain, synthetic_frames(folder, config, names, frames_per_domain, position), [None]))
    model = build_model(config, domains)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, betas=config.betas, weight_decay=config.weight_decay)
    trained, optimizer = accelerator.prepare(model, optimizer)
    probabilities = torch.tensor([d.config.weight for d in domains], dtype=torch.float64)
    probabilities /= probabilities.sum()
    generator = torch.Generator().manual_seed(0)
    seconds = []
    for step in range(warmup + steps):
        started = time.perf_counter()
        training_step(trained, optimizer, accelerator, domains, probabilities, generator, config, temperature=1.0)
        if step >= warmup:
            seconds.append(time.perf_counter() - started)
    # The work of a step, robust to other load: CPU time on one thread (with several, threads that
    # wait for a descheduled peer spin and count CPU time too).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    cpu_seconds = []
    for _ in range(cpu_steps):
        started = time.process_time()
        training_step(trained, optimizer, accelerator, domains, probabilities, generator, config, temperature=1.0)
        cpu_seconds.append(time.process_time() - started)
    torch.set_num_threads(threads)
    started = time.perf_counter()
    validation_loss(model, domains[0], config.validation_frames)
    validation_seconds = time.perf_counter() - started
    median = statistics.median(seconds)
    validations = config.steps // config.validate_every + 1
    projected = config.steps * median + validations * len(domains) * validation_seconds
    numbers = {
        "batch_size": config.batch_size,
        "step_ms_median": round(median * 1000, 1),
        "step_ms_best": round(min(seconds) * 1000, 1),
        "step_ms_p90": round(float(np.quantile(seconds, 0.9)) * 1000, 1),
        "samples_per_second": round(config.batch_size / median, 1),
        "validation_seconds_per_domain": round(validation_seconds, 2),
        "recipe_steps": config.steps,
        "recipe_epochs_of_200k": round(config.steps * config.batch_size / RECIPE_FRAMES, 2),
        "projected_training_hours": round(projected / 3600, 2),
        "projected_training_hours_at_best_step": round((config.steps * min(seconds) + validations * len(domains) * validation_seconds) / 3600, 2),
        "step_cpu_ms_one_thread": round(min(cpu_seconds) * 1000, 1),
        # What the recipe's steps cost in CPU-core hours: 2 cores give at most 2 of them per hour.
        "recipe_core_hours": round(config.steps * min(cpu_seconds) / 3600, 2),
        "parameters": {"extractor": sum(p.numel() for p in model.extractor.parameters()),
                       "heads": sum(p.numel() for p in model.heads.parameters())},
    }
    return numbers, model, domains[0]


@torch.no_grad()
def time_policy_step(model, domain, calls: int) -> dict:
    """Extractor (hard) + backbone + head at batch 1, as `Policy.act` runs them each control step, on
    one thread: at batch 1 a second thread gains little, and on a loaded machine it makes the
    latency jump (waiting for a descheduled peer), while one thread stays steady."""
    extractor, head = model.extractor.eval(), model.heads[domain.name].eval()
    camera = torch.randint(0, 256, (1, 3, CAMERA_SIZE, CAMERA_SIZE), dtype=torch.uint8)
    instruction = [INSTRUCTIONS[0]]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    seconds = []
    for call in range(calls + 10):
        started = time.perf_counter()
        universal = extractor(camera, instruction, mode="hard")
        head(extractor.encode_views(camera[:, None]).tokens, universal.u)
        if call >= 10:
            seconds.append(time.perf_counter() - started)
    torch.set_num_threads(threads)
    return {"threads": 1, "policy_step_ms_median": round(statistics.median(seconds) * 1000, 2),
            "policy_step_ms_best": round(min(seconds) * 1000, 2), "policy_step_ms_p90": round(float(np.quantile(seconds, 0.9)) * 1000, 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=RECIPE, help="pretraining recipe (default: the shipped one)")
    parser.add_argument("--steps", type=int, default=40, help="timed training steps")
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--cpu-steps", type=int, default=10, help="steps timed in CPU time on one thread")
    parser.add_argument("--frames-per-domain", type=int, default=3000, help="synthetic frames per domain (memory-mapped)")
    parser.add_argument("--policy-calls", type=int, default=200)
    parser.add_argument("--out", type=Path, default=RESULT, help="where the result JSON goes")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    args = parser.parse_args()

    config = load_pretrain_config(args.config)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as folder:
        training, model, domain = time_training(config, Path(folder), args.frames_per_domain, args.steps, args.warmup, args.cpu_steps)
        policy = time_policy_step(model, domain, args.policy_calls)
    size = config.model.image_size
    result = {
        "recipe": str(args.config.relative_to(ROOT) if args.config.is_relative_to(ROOT) else args.config),
        "model": config.model.model_dump(mode="json"),
        "training": training,
        "policy": policy,
        "memory": {
            "peak_rss_gb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
            "frame_stores_gb_for_200k_frames": round(RECIPE_FRAMES * 3 * size * size / 2**30, 2),
        },
        "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(), "platform": platform.platform(),
                    "python": sys.version.split()[0], "torch": torch.__version__,
                    "load_average_before": [round(x, 2) for x in load_before],
                    "load_average_after": [round(x, 2) for x in os.getloadavg()]},
        "command": "python benchmarks/pretrain_speed.py " + " ".join(sys.argv[1:]),
    }
    write_text_atomic(args.out, json.dumps(result, indent=2) + "\n")
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{training['step_ms_median']:.0f} ms per step at batch {training['batch_size']} (best {training['step_ms_best']:.0f}); "
              f"recipe: {training['recipe_steps']} steps ≈ {training['projected_training_hours']:.2f} h; "
              f"policy step {policy['policy_step_ms_median']:.1f} ms (one thread); peak RSS {result['memory']['peak_rss_gb']} GB")


if __name__ == "__main__":
    main()
