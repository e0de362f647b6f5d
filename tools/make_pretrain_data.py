#!/usr/bin/env python3
"""Generate uniact-mini's pretraining data: every dataset the pretraining recipe lists.

    .venv/bin/python tools/make_pretrain_data.py --dry-run        # print the plan, generate nothing
    .venv/bin/python tools/make_pretrain_data.py                  # generate; run it again to resume
    .venv/bin/python tools/make_pretrain_data.py --scale 0.01 --out /tmp/pretrain-tiny   # a tiny run
    .venv/bin/python tools/make_pretrain_data.py --recipe R --like runs/pretrain-data   # R's cameras, those episodes

The recipe (`configs/pretrain/uniact-mini.yaml`) is the one place the data mix is defined: each
domain is an (arm, control interface) pair and lists one dataset folder per task,
`.../<arm>_<interface>/<task>`. This tool collects into exactly those folders (or the same
layout under `--out`), so the recipe trains on what it generates:

- `--frames` (200K) over the datasets, each sized in episodes from the expert's episode length
  for that arm and task (two headless seeds, measured now): an even split when it fits the time
  budget `--minutes` (60), else fewer frames for the domains that cost more per frame
  (`frame_shares`), the total unchanged;
- on top of them, the datasets a domain lists under `fixed_datasets`: that many episodes of that
  task from that seed (scaled by `--scale`), outside the split's budget, so that adding one
  leaves the split as it was;
- the template workspace of each domain (`new-robot ARM --interface IFACE`) under
  `<data folder>/workspaces/`, recording its `primary` camera (128 x 128), and the cameras of
  the domain's `extra_camera_keys` (e.g. `wrist`) where the recipe's backbone reads more views;
- randomized table colour, light direction and camera pose (`SCENE`; a fixed dataset may set its
  own `camera_jitter`), one seed range per dataset (split dataset k starts at seed k *
  SEED_STRIDE), the task variant `--variant` (easy).

Datasets are collected `--jobs` at a time (one process each, longest first), every one with
`collect(..., resume=True)`: an interrupted run loses at most the uncommitted episodes of the
datasets in progress, and running the same command again continues where it stopped.

The cost per frame of a domain is the CPU time of one rendered expert episode, measured when the
plan is made, plus the writing cost measured for `collect` (`WRITE_SECONDS_PER_FRAME`); the ETA
divides their sum by the speed-up of two processes on two cores, so other work on the machine
makes the real run slower. Measured costs vary from run to run (other load, CPU steal), and with
them the split, so the first run writes its plan to `plan.json` in the data folder and every
later run keeps the episodes it gave each split dataset still at the same seed (`--replan`
plans afresh; a dataset is then continued to its new size).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path

from uniact_adapt.collect import CollectConfig, collect, rollout_expert
from uniact_adapt.pretraining.config import load_pretrain_config
from uniact_adapt.scaffold import new_robot
from uniact_adapt.sim.scene import SceneConfig
from uniact_adapt.workspace import load_workspace

REPO = Path(__file__).resolve().parents[1]
DEFAULT_RECIPE = REPO / "configs" / "pretrain" / "uniact-mini.yaml"
# Table colour and light drawn per episode; the camera moves up to 3 cm (about 2 degrees of view).
SCENE = SceneConfig(randomize_table_colour=True, randomize_light=True, camera_jitter=0.03)
# Dataset k collects seeds k * SEED_STRIDE, ...: its own layouts, all below the eval seeds (100000).
SEED_STRIDE = 2000
# What `collect` adds per recorded frame to simulating and rendering it (LeRobot add_frame, AV1
# video, per-episode statistics, commits): 6.4 ms, measured on 6 xArm6 stack_colors episodes of
# one 128 x 128 camera on the 2-core machine.
WRITE_SECONDS_PER_FRAME = 0.006


@dataclass(frozen=True)
class Dataset:
    """One dataset to collect: a task on one domain."""

    domain: str
    arm: str
    interface: str
    task: str
    out: Path
    seed: int
    episodes: int
    cameras: tuple[str, ...]
    steps_per_episode: float  # the expert's, measured
    seconds_per_frame: float  # estimated: simulation and rendering, plus writing
    fixed: bool = False  # one of the recipe's fixed_datasets, not of the split
    camera_jitter: float = SCENE.camera_jitter

    @property
    def frames(self) -> int:
        return round(self.episodes * self.steps_per_episode)

    @property
    def seconds(self) -> float:
        return self.frames * self.seconds_per_frame


def expert_steps(arm: str, task: str, variant: str, workspace: Path) -> float:
    """Mean expert episode length of two seeds, measured now (a tool never reads committed benchmark results)."""
    env = load_workspace(workspace).sim_env(task=task, variant=variant, cameras=[])
    try:
        return sum(rollout_expert(env, seed).length for seed in (0, 1)) / 2
    finally:
        env.close()


def rendered_seconds_per_step(workspace: Path, task: str, variant: str, cameras: tuple[str, ...]) -> float:
    """Simulation, IK and rendering of the cameras per control step, in one expert episode
    (CPU time: what it costs on a core of its own, whatever else the machine is running)."""
    env = load_workspace(workspace).sim_env(task=task, variant=variant, cameras=list(cameras), scene_config=SCENE)
    try:
        started = time.process_time()
        length = rollout_expert(env, 0).length
        return (time.process_time() - started) / length
    finally:
        env.close()


def frame_shares(costs: list[float], frames: int, budget: float) -> tuple[list[float], float]:
    """Frames per dataset, `frames` in all: an even split when its single-process time (costs in
    seconds per frame) fits the budget (seconds), else shares proportional to cost ** -alpha with
    the smallest alpha in [0, 1] that fits (alpha = 1 gives every dataset the same time; it is
    used, over budget, when nothing fits). Returns the shares and alpha."""

    def shares(alpha: float) -> list[float]:
        weights = [c**-alpha for c in costs]
        return [frames * w / sum(weights) for w in weights]

    def seconds(alpha: float) -> float:
        return sum(f * c for f, c in zip(shares(alpha), costs))

    if seconds(0.0) <= budget or seconds(1.0) > budget:
        alpha = 0.0 if seconds(0.0) <= budget else 1.0
        return shares(alpha), alpha
    low, high = 0.0, 1.0
    for _ in range(30):
        low, high = (low, (low + high) / 2) if seconds((low + high) / 2) <= budget else ((low + high) / 2, high)
    return shares(high), high


def plan(
    recipe_path: Path,
    out: Path | None,
    frames: int,
    variant: str,
    workspace_root: Path,
    budget: float,
    scale: float = 1.0,
    like: Path | None = None,
) -> tuple[list[Dataset], dict[str, Path], float | None]:
    """Every dataset of the recipe, sized and costed; the workspace of each domain (written under
    `workspace_root`); the split's alpha (None with `like`). The split datasets share `frames` within `budget`
    single-process seconds; a fixed dataset has its own episodes (times `scale`) and seed. With
    `like` (a data folder of the same layout), every dataset takes the episodes of its namesake
    there instead: the same episodes, e.g. recorded with more cameras."""
    recipe = load_pretrain_config(recipe_path)
    targets = [(domain, path, domain.fixed_datasets.get(path.name)) for domain in recipe.domains for path in domain.datasets]
    split_count = sum(fixed is None for _, _, fixed in targets)
    for domain, path, fixed in targets:
        # Split dataset k collects seeds from k * SEED_STRIDE: a fixed one must start above them all.
        if fixed is not None and fixed.seed < split_count * SEED_STRIDE:
            raise SystemExit(
                f"{recipe_path}: {domain.name}: fixed_datasets: {path.name}: seed {fixed.seed} falls in the split "
                f"datasets' seed ranges; use a seed >= {split_count * SEED_STRIDE}"
            )
    workspaces, step_cost, measured = {}, {}, []
    for domain, path, fixed in targets:
        task = fixed.task if fixed else path.name
        if domain.name not in workspaces:
            workspaces[domain.name] = new_robot(domain.arm, interface=domain.interface, out=workspace_root / domain.name, force=True)
        workspace = workspaces[domain.name]
        load_workspace(workspace).sim_env(task=task, variant=variant, cameras=[]).close()  # the arm must be able to do the task
        if domain.name not in step_cost:
            step_cost[domain.name] = (
                rendered_seconds_per_step(workspace, task, variant, tuple(domain.backbone_cameras)) + WRITE_SECONDS_PER_FRAME
            )
        measured.append((task, expert_steps(domain.arm, task, variant, workspace), step_cost[domain.name]))
    fixed_episodes = [max(1, round(fixed.episodes * scale)) if fixed else 0 for _, _, fixed in targets]
    split = [m for m, (_, _, fixed) in zip(measured, targets) if fixed is None]
    # Episodes are whole: keep one episode per split dataset of the budget for rounding up.
    rounding = sum(steps * cost for _, steps, cost in split)
    shares, alpha = frame_shares([cost for _, _, cost in split], frames, budget - rounding)
    shares, datasets, split_index = iter(shares), [], 0
    for (domain, path, fixed), (task, steps, cost), episodes in zip(targets, measured, fixed_episodes):
        if fixed is None:
            episodes, seed, split_index = max(1, math.ceil(next(shares) / steps)), split_index * SEED_STRIDE, split_index + 1
        else:
            seed = fixed.seed
        if like is not None:
            episodes, alpha = episodes_of(like / path.parent.name / path.name), None
        datasets.append(
            Dataset(
                domain=domain.name,
                arm=domain.arm,
                interface=domain.interface,
                task=task,
                out=(out / path.parent.name / path.name) if out else path,
                seed=seed,
                episodes=episodes,
                cameras=tuple(domain.backbone_cameras),
                steps_per_episode=steps,
                seconds_per_frame=cost,
                fixed=fixed is not None,
                camera_jitter=SCENE.camera_jitter if fixed is None or fixed.camera_jitter is None else fixed.camera_jitter,
            )
        )
    return datasets, workspaces, alpha


PLAN_FILE = "plan.json"  # in the data folder: the episodes each dataset was planned to hold


def keep_saved_plan(datasets: list[Dataset], data_root: Path) -> tuple[list[Dataset], int]:
    """`datasets` with the episodes of the data folder's saved plan for each split dataset that
    it lists at the same task and seed (a fixed dataset's episodes are the recipe's), and how many
    it kept."""
    saved = saved_plan(data_root)

    def kept(dataset: Dataset) -> Dataset:
        entry = saved.get(plan_key(dataset, data_root))
        if dataset.fixed or entry is None or (entry["task"], entry["seed"]) != (dataset.task, dataset.seed):
            return dataset
        return replace(dataset, episodes=entry["episodes"])

    result = [kept(d) for d in datasets]
    return result, sum(a is not b for a, b in zip(result, datasets))


def saved_plan(data_root: Path) -> dict[str, dict]:
    """The data folder's plan.json entries by dataset (empty before the first run)."""
    saved_file = data_root / PLAN_FILE
    return json.loads(saved_file.read_text())["datasets"] if saved_file.is_file() else {}


def plan_key(dataset: Dataset, data_root: Path) -> str:
    return dataset.out.relative_to(data_root).as_posix() if dataset.out.is_relative_to(data_root) else str(dataset.out)


def save_plan(datasets: list[Dataset], data_root: Path) -> None:
    from uniact_adapt.config import write_text_atomic

    saved = saved_plan(data_root)
    saved |= {plan_key(d, data_root): {"task": d.task, "seed": d.seed, "episodes": d.episodes} for d in datasets}
    write_text_atomic(data_root / PLAN_FILE, json.dumps({"datasets": dict(sorted(saved.items()))}, indent=2) + "\n")


def parallel_speedup(jobs: int) -> float:
    # Two processes on two cores run 1.2-1.6x faster than one (shared/reference/environment.md).
    return 1.0 if jobs == 1 else 1.4


def split_label(datasets: list[Dataset], alpha: float | None, kept: int = 0) -> str:
    """How the split datasets were sized (`alpha`: the fresh plan's; None: --like; `kept` of them
    as the saved plan had them), for the plan's summary line."""
    if alpha is None:
        return "the episodes of --like"
    fresh = "an even split" if alpha == 0 else f"frames proportional to cost ** -{alpha:.2f} to fit the budget"
    if kept == sum(not d.fixed for d in datasets):
        return f"as {PLAN_FILE} planned them"
    return fresh if not kept else f"{kept} split datasets as {PLAN_FILE} planned them, the others {fresh}"


def print_plan(datasets: list[Dataset], jobs: int, split: str) -> None:
    print(f"{'dataset':<40} {'episodes':>8} {'steps/ep':>8} {'frames':>7} {'ms/frame':>8} {'minutes':>7}")
    for d in datasets:
        print(
            f"{d.domain + '/' + d.out.name:<40} {d.episodes:>8} {d.steps_per_episode:>8.0f} {d.frames:>7} "
            f"{1000 * d.seconds_per_frame:>8.1f} {d.seconds / 60:>7.1f}"
        )
    domains = sorted({d.domain for d in datasets})
    frames, seconds = sum(d.frames for d in datasets), sum(d.seconds for d in datasets)
    print(
        f"{len(domains)} domains ({', '.join(domains)}), {len({d.arm for d in datasets})} arms, "
        f"{len({d.interface for d in datasets})} interfaces, {len({d.task for d in datasets})} tasks; "
        f"cameras {', '.join(sorted({c for d in datasets for c in d.cameras}))}"
    )
    print(
        f"{sum(d.episodes for d in datasets)} episodes, about {frames} frames ({split}); "
        f"ETA {seconds / parallel_speedup(jobs) / 60:.0f} min with {jobs} jobs ({seconds / 60:.0f} min of single-process work)",
        flush=True,
    )


def _info(root: Path) -> dict | None:
    info = root / "meta" / "info.json"
    return json.loads(info.read_text()) if info.exists() else None


def total_frames(root: Path) -> int:
    info = _info(root)
    return info["total_frames"] if info else 0


def episodes_of(root: Path) -> int:
    """The episodes an existing dataset holds (for --like)."""
    info = _info(root)
    if not info:
        raise SystemExit(f"--like: {root} is not a dataset (no meta/info.json); give a data folder of the recipe's layout")
    return info["total_episodes"]


def collect_dataset(dataset: Dataset, workspace: Path, variant: str) -> dict:
    """Collect (or continue) one dataset; its report, with the frames it holds and this run added."""
    config = CollectConfig(
        episodes=dataset.episodes,
        task=dataset.task,
        variant=variant,
        seed=dataset.seed,
        cameras=list(dataset.cameras),
        scene=SCENE.model_copy(update={"camera_jitter": dataset.camera_jitter}),
    )
    before = total_frames(dataset.out)
    report = collect(load_workspace(workspace), dataset.out, config, resume=True, progress=False)
    frames = total_frames(dataset.out)
    return {**report.to_json(), "frames": frames, "new_frames": frames - before}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--recipe", type=Path, default=DEFAULT_RECIPE, help="Pretraining recipe whose datasets to generate.")
    parser.add_argument("--out", type=Path, default=None, help="Write the datasets under this folder instead of the recipe's paths.")
    parser.add_argument("--frames", type=int, default=200_000, help="Frames in all, split evenly over the datasets.")
    parser.add_argument("--scale", type=float, default=1.0, help="Multiply --frames (e.g. 0.01 for a quick check).")
    parser.add_argument("--variant", default="easy", help="Task variant of every dataset.")
    parser.add_argument("--jobs", type=int, default=2, help="Datasets collected at a time (one process each).")
    parser.add_argument(
        "--minutes", type=float, default=60.0, help="Time budget: fewer frames go to the costlier domains when an even split would not fit."
    )
    parser.add_argument(
        "--like",
        type=Path,
        default=None,
        help="Give every dataset the episodes of its namesake in this data folder (same seeds, so the same episodes).",
    )
    parser.add_argument("--replan", action="store_true", help=f"Split the frames afresh, not as the data folder's {PLAN_FILE} did.")
    parser.add_argument("--dry-run", action="store_true", help="Print the plan only.")
    args = parser.parse_args(argv)
    frames = round(args.frames * args.scale)
    budget = args.minutes * 60 * parallel_speedup(args.jobs)
    # The data folder holding the domains' folders (the recipe's runs/pretrain-data), or --out.
    data_root = args.out or load_pretrain_config(args.recipe).domains[0].datasets[0].parent.parent

    def planned(workspace_root: Path) -> tuple[list[Dataset], dict[str, Path], str]:
        datasets, workspaces, alpha = plan(args.recipe, args.out, frames, args.variant, workspace_root, budget, args.scale, args.like)
        kept = 0
        if not (args.replan or args.like):
            datasets, kept = keep_saved_plan(datasets, data_root)
        return datasets, workspaces, split_label(datasets, alpha, kept)

    if args.dry_run:
        with tempfile.TemporaryDirectory() as scratch:
            datasets, _, split = planned(Path(scratch))
            print_plan(datasets, args.jobs, split)
        return
    datasets, workspaces, split = planned(data_root / "workspaces")
    print_plan(datasets, args.jobs, split)
    save_plan(datasets, data_root)
    started, done_frames, new_frames, new_episodes, estimated_done = time.monotonic(), 0, 0, 0, 0.0
    estimated_all = sum(d.seconds for d in datasets)
    # Longest first, so that the last datasets running side by side finish close together.
    order = sorted(datasets, key=lambda d: -d.seconds)
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(collect_dataset, d, workspaces[d.domain], args.variant): d for d in order}
        for future in as_completed(futures):
            dataset, report = futures[future], future.result()
            done_frames, new_frames, new_episodes = (
                done_frames + report["frames"],
                new_frames + report["new_frames"],
                new_episodes + report["new_episodes"],
            )
            estimated_done += dataset.seconds
            elapsed = time.monotonic() - started
            eta = elapsed * (estimated_all - estimated_done) / estimated_done
            print(
                f"done {dataset.domain}/{dataset.out.name}: {report['episodes']} episodes ({report['new_episodes']} new, "
                f"{report['seconds'] / max(report['new_episodes'], 1):.1f} s each), {report['frames']} frames, "
                f"{report['failures']} expert failures; {done_frames} frames in {elapsed / 60:.1f} min, about {eta / 60:.0f} min left",
                flush=True,
            )
    elapsed = time.monotonic() - started
    print(
        f"finished: {done_frames} frames; this run added {new_episodes} episodes, {new_frames} frames in {elapsed / 60:.1f} min "
        f"({elapsed / max(new_episodes, 1):.2f} s per episode, {1000 * elapsed / max(new_frames, 1):.1f} ms per frame, wall)",
        flush=True,
    )


if __name__ == "__main__":
    sys.exit(main())
