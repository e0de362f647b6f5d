"""Pretraining speed of the shipped uniact-mini recipe on this machine (issue 5's budget).

    .venv/bin/python -m benchmarks.pretrain_speed --json      # writes benchmarks/results/pretrain_speed.json

Runs the trainer's own steps (`pretraining.trainer.training_step`: domain draw, frame-store
gather, augmentation, soft-mode extractor + backbone + that domain's MLP head, Huber loss, the
recipe's training aids (object and goal terms, the counterfactual instructions' extractor pass),
AdamW, clipping; and `goal_warmup_step`, the goal warm-up's step) on synthetic frame stores shaped
like the recipe's domains (action, proprio and object-pixel names from the robot templates, as
`collect` records them; frames at the model's input size, memory-mapped from disk like real ones;
a `lift` scene whose cubes the counterfactual instructions name), and reports:
- ms per training step at the recipe's batch size (median and best of `--steps` timed steps),
  likewise per goal warm-up step when the recipe has a warm-up (`warmup_steps` > 0), and the
  projected training wall time of the recipe: warm-up steps × their median + steps × median +
  its validation passes; also the CPU time of each kind of step on one thread and what the
  recipe's steps (warm-up included) cost in core-hours, a measure of the work that other load on
  the machine does not inflate (`recipe_epochs_of_200k` counts the recipe's steps, not the
  warm-up's);
- policy latency per control step: extractor (hard code) + backbone + head (with the arm's
  proprio when it reads it) at batch 1, from a camera image at the templates' 128² resolution
  (the instruction embedding is cached, as in a control loop), on one thread;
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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from uniact_adapt.config import write_text_atomic
from uniact_adapt.data.recording import TCP_SLOT, dataset_features
from uniact_adapt.interfaces import RobotInterface
from uniact_adapt.pretraining.config import DomainConfig, PretrainConfig, load_pretrain_config
from uniact_adapt.pretraining.frames import DomainFrames, FrameStore
from uniact_adapt.pretraining.trainer import (
    Domain,
    RecordedTask,
    build_domain,
    build_model,
    goal_warmup_step,
    gripper_dimensions,
    training_step,
    validates_after,
    validation_loss,
)
from uniact_adapt.sim.tasks import get_task
from uniact_adapt.templates import load_template

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "configs" / "pretrain" / "uniact-mini.yaml"
RESULT = ROOT / "benchmarks" / "results" / "pretrain_speed.json"
RECIPE_FRAMES = 200_000  # the target data size
CAMERA_SIZE = 128  # the robot templates' camera resolution
EPISODE_LENGTH = 150
INSTRUCTIONS = [
    "lift the red cube",
    "push the blue cube to the green square",
    "put the yellow cube in the tray",
    "stack the red cube on the blue cube",
]
# The task the synthetic recordings record: its cubes fill the object slots, and the counterfactual
# instructions name them as they name a real `lift` dataset's.
SCENE = RecordedTask("lift", "easy")


def synthetic_frames(
    folder: Path, config: PretrainConfig, action_names: list[str], frames: int, seed: int, other_views: int = 0
) -> DomainFrames:
    """A memory-mapped frame store of random frames and smooth actions, shaped like a real one;
    it also serves as each of `other_views` more cameras (the cost of a view is its gather and its pass)."""
    rng = np.random.default_rng(seed)
    size = config.model.image_size
    images = np.lib.format.open_memmap(folder / f"frames-{seed}.npy", mode="w+", dtype=np.uint8, shape=(frames, 3, size, size))
    images[:] = rng.integers(0, 256, images.shape, dtype=np.uint8)
    images.flush()
    episode = np.arange(frames) // EPISODE_LENGTH
    actions = np.sin(np.arange(frames)[:, None] / 10.0 + np.arange(len(action_names)))
    actions[:, -1] = (np.arange(frames) % EPISODE_LENGTH) < EPISODE_LENGTH // 2
    store = FrameStore(
        folder=folder,
        frames=np.load(folder / f"frames-{seed}.npy", mmap_mode="r"),
        actions=actions,
        episode_index=episode,
        instruction_index=episode % len(INSTRUCTIONS),
        instructions=INSTRUCTIONS,
        action_names=action_names,
        dataset_fingerprint="synthetic",
    )
    return DomainFrames.join([store], tuple([store] for _ in range(other_views)))


def synthetic_pixels(names: list[str], episode_index: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, 3 · slots) rows like `observation.pixels.<camera>`: the TCP slots moving, the scene's
    cubes still at random places in the image, the other object slots empty."""
    tcp_slots = sum(name.endswith(f"{TCP_SLOT}.x") for name in names)
    cubes = get_task(SCENE.name).nameable_cubes(SCENE.variant)
    pixels = np.zeros((len(episode_index), len(names) // 3, 3))
    pixels[:, :tcp_slots, :2] = 0.5 * np.sin(np.arange(len(episode_index))[:, None, None] / 20.0 + np.arange(2))
    pixels[:, tcp_slots : tcp_slots + cubes, :2] = rng.uniform(-0.7, 0.7, (episode_index.max() + 1, cubes, 2))[episode_index]
    pixels[:, : tcp_slots + cubes, 2] = 1.0
    return pixels.reshape(len(episode_index), -1)


def synthetic_domain(folder: Path, config: PretrainConfig, domain: DomainConfig, frames: int, seed: int) -> Domain:
    """The domain built from a synthetic recording of its arm and interface, carrying what the
    recipe reads: proprio when its heads read it, object pixels for the object and goal terms,
    and the scene's task for the counterfactual instructions."""
    spec = load_template(domain.arm)[0]
    features = dataset_features(spec, RobotInterface(domain.interface, spec), spec.camera_names)
    recording = synthetic_frames(folder, config, features[domain.action_key]["names"], frames, seed, len(domain.extra_camera_keys))
    rng = np.random.default_rng(seed)
    proprio = pixels = None
    if config.use_proprio:
        names = features[domain.proprio_key]["names"]
        # The arm's joints move smoothly; the gripper openings follow the gripper commands.
        values = np.sin(np.arange(frames)[:, None] / 15.0 + np.arange(len(names)))
        values[:, gripper_dimensions(names)] = recording.actions[:, gripper_dimensions(recording.action_names)]
        proprio = (values, names)
    if config.reads_pixels:
        names = features[domain.pixels_key]["names"]
        pixels = (synthetic_pixels(names, recording.episode_index, rng), names)
    store_tasks = [SCENE if config.goal_counterfactual_share > 0 else None]
    return build_domain(config, domain, recording, store_tasks, proprio, pixels)


@dataclass(frozen=True)
class StepTimes:
    wall: list[float]  # seconds of each timed step at the default threads
    cpu_one_thread: list[float]  # CPU seconds of each step timed on one thread

    @property
    def median(self) -> float:
        return statistics.median(self.wall)

    def numbers(self, prefix: str) -> dict:
        return {
            f"{prefix}_ms_median": round(self.median * 1000, 1),
            f"{prefix}_ms_best": round(min(self.wall) * 1000, 1),
            f"{prefix}_ms_p90": round(float(np.quantile(self.wall, 0.9)) * 1000, 1),
            f"{prefix}_cpu_ms_one_thread": round(min(self.cpu_one_thread) * 1000, 1),
        }


def time_steps(step: Callable[[], object], steps: int, untimed: int, cpu_steps: int) -> StepTimes:
    """Wall times of `steps` calls after `untimed` ones (caches, allocator), then the CPU times of
    `cpu_steps` more on one thread: the work of a step, robust to other load (with several
    threads, those that wait for a descheduled peer spin and count CPU time too)."""
    wall = []
    for call in range(untimed + steps):
        started = time.perf_counter()
        step()
        if call >= untimed:
            wall.append(time.perf_counter() - started)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    cpu = []
    for _ in range(cpu_steps):
        started = time.process_time()
        step()
        cpu.append(time.process_time() - started)
    torch.set_num_threads(threads)
    return StepTimes(wall, cpu)


def time_training(config: PretrainConfig, folder: Path, frames_per_domain: int, steps: int, untimed: int, cpu_steps: int):
    """Numbers of the recipe's training step (and goal warm-up step), and the model and a domain it
    trained (for the policy timing)."""
    from accelerate import Accelerator

    accelerator = Accelerator(cpu=True)
    domains = [synthetic_domain(folder, config, domain, frames_per_domain, position) for position, domain in enumerate(config.domains)]
    model = build_model(config, domains)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, betas=config.betas, weight_decay=config.weight_decay)
    trained, optimizer = accelerator.prepare(model, optimizer)
    probabilities = torch.tensor([d.config.weight for d in domains], dtype=torch.float64)
    probabilities /= probabilities.sum()
    generator = torch.Generator().manual_seed(0)

    def timed(step_function) -> StepTimes:
        return time_steps(
            lambda: step_function(trained, optimizer, accelerator, domains, probabilities, generator, config, temperature=1.0),
            steps,
            untimed,
            cpu_steps,
        )

    # In the order a run takes them: the warm-up's steps first.
    warmup = timed(goal_warmup_step) if config.goal_warmup_steps else None
    training = timed(training_step)
    started = time.perf_counter()
    validation_loss(model, domains[0], config.validation_frames)
    validation_seconds = time.perf_counter() - started
    validations = sum(validates_after(step, config) for step in range(1, config.goal_warmup_steps + config.steps + 1))
    validating = validations * len(domains) * validation_seconds

    def recipe_seconds(seconds_of: Callable[[StepTimes], float]) -> float:
        """The recipe's steps, warm-up included, at `seconds_of` each kind of step."""
        return config.steps * seconds_of(training) + (config.goal_warmup_steps * seconds_of(warmup) if warmup else 0.0)

    numbers = {
        "batch_size": config.batch_size,
        **training.numbers("step"),
        "samples_per_second": round(config.batch_size / training.median, 1),
        "warmup_steps": config.goal_warmup_steps,
        **(warmup.numbers("warmup_step") if warmup else {}),
        "validation_seconds_per_domain": round(validation_seconds, 2),
        "recipe_steps": config.steps,
        "recipe_epochs_of_200k": round(config.steps * config.batch_size / RECIPE_FRAMES, 2),
        "projected_training_hours": round((recipe_seconds(lambda times: times.median) + validating) / 3600, 2),
        "projected_training_hours_at_best_step": round((recipe_seconds(lambda times: min(times.wall)) + validating) / 3600, 2),
        # What the recipe's steps cost in CPU-core hours: 2 cores give at most 2 of them per hour.
        "recipe_core_hours": round(recipe_seconds(lambda times: min(times.cpu_one_thread)) / 3600, 2),
        "parameters": {
            "extractor": sum(p.numel() for p in model.extractor.parameters()),
            "heads": sum(p.numel() for p in model.heads.parameters()),
        },
    }
    return numbers, model, domains[0]


@torch.no_grad()
def time_policy_step(model, domain, calls: int) -> dict:
    """Extractor (hard) + backbone + head (proprio in, when it reads it) at batch 1, as `Policy.act`
    runs them each control step (execution `ensemble` predicts a chunk every step), on one
    thread: at batch 1 a second thread gains little, and on a loaded machine it makes the
    latency jump (waiting for a descheduled peer), while one thread stays steady."""
    extractor, head = model.extractor.eval(), model.heads[domain.name].eval()
    views = torch.randint(0, 256, (1, len(domain.head_config.backbone_cameras), 3, CAMERA_SIZE, CAMERA_SIZE), dtype=torch.uint8)
    instruction = [INSTRUCTIONS[0]]
    proprio = None if domain.proprio is None else domain.proprio[:1]  # already normalized, as `Policy` gives it
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    seconds = []
    for call in range(calls + 10):
        started = time.perf_counter()
        universal = extractor(views[:, 0], instruction, mode="hard")
        head(extractor.encode_views(views).tokens, universal.u, proprio)
        if call >= 10:
            seconds.append(time.perf_counter() - started)
    torch.set_num_threads(threads)
    return {
        "threads": 1,
        "policy_step_ms_median": round(statistics.median(seconds) * 1000, 2),
        "policy_step_ms_best": round(min(seconds) * 1000, 2),
        "policy_step_ms_p90": round(float(np.quantile(seconds, 0.9)) * 1000, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=RECIPE, help="pretraining recipe (default: the shipped one)")
    parser.add_argument("--steps", type=int, default=40, help="timed steps of each kind (training, goal warm-up)")
    parser.add_argument("--untimed", type=int, default=5, help="untimed steps of each kind before the timed ones")
    parser.add_argument("--cpu-steps", type=int, default=10, help="steps timed in CPU time on one thread")
    parser.add_argument("--frames-per-domain", type=int, default=3000, help="synthetic frames per domain (memory-mapped)")
    parser.add_argument("--policy-calls", type=int, default=200)
    parser.add_argument("--results", type=Path, default=RESULT, help="where the result JSON goes")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    args = parser.parse_args()

    config = load_pretrain_config(args.config)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as folder:
        training, model, domain = time_training(config, Path(folder), args.frames_per_domain, args.steps, args.untimed, args.cpu_steps)
        policy = time_policy_step(model, domain, args.policy_calls)
    size, views = config.model.image_size, max(len(d.backbone_cameras) for d in config.domains)
    result = {
        "recipe": str(args.config.relative_to(ROOT) if args.config.is_relative_to(ROOT) else args.config),
        "model": config.model.model_dump(mode="json"),
        "training": training,
        "policy": policy,
        "memory": {
            "peak_rss_gb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
            # One store per camera the backbone reads.
            "frame_stores_gb_for_200k_frames": round(RECIPE_FRAMES * views * 3 * size * size / 2**30, 2),
        },
        "machine": {
            "cpus": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "platform": platform.platform(),
            "python": sys.version.split()[0],
            "torch": torch.__version__,
            "load_average_before": [round(x, 2) for x in load_before],
            "load_average_after": [round(x, 2) for x in os.getloadavg()],
        },
        "command": "python -m benchmarks.pretrain_speed " + " ".join(sys.argv[1:]),
    }
    write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    if args.json:
        print(json.dumps(result))
    else:
        warmup = (
            f"{training['warmup_steps']} warm-up steps of {training['warmup_step_ms_median']:.0f} ms + " if training["warmup_steps"] else ""
        )
        print(
            f"{training['step_ms_median']:.0f} ms per step at batch {training['batch_size']} (best {training['step_ms_best']:.0f}); "
            f"recipe: {warmup}{training['recipe_steps']} steps ≈ {training['projected_training_hours']:.2f} h; "
            f"policy step {policy['policy_step_ms_median']:.1f} ms (one thread); peak RSS {result['memory']['peak_rss_gb']} GB"
        )


if __name__ == "__main__":
    main()
