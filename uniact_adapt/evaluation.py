"""Closed-loop evaluation in PyBullet: `uniact-adapt eval`.

Each episode resets the workspace's task with its own seed, then loops camera images →
policy → action → interface → joint command (safety envelope) → physics, until the task's
success check holds or `max_steps` control steps pass. Reports the success rate with a Wilson
95% interval, per-episode results and the policy's latency per control step.

Results are named and labelled by head (`eval-HEAD-TASK-VARIANT-seedSEED.json`, videos alike), so
heads sharing a folder keep their own; the file records the head's name and folder and the
extractor (name, weights hash). Steps whose action the safety envelope refused as non-finite
(the last safe command held) are counted per episode and in total.

With `workers` > 1 episodes run in that many forked processes, each with its own simulator and a
copy of the policy; an episode depends only on its seed, so the results are those of one process.
"""

from __future__ import annotations

import contextlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from uniact_adapt.config import write_text_atomic
from uniact_adapt.errors import UniactError
from uniact_adapt.policy import Policy
from uniact_adapt.processes import forked_pool
from uniact_adapt.sim.env import SimEnv
from uniact_adapt.sim.video import VideoWriter, tile


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """95% confidence interval of a success rate (Wilson score: sensible at 0% and 100% too)."""
    if trials == 0:
        return 0.0, 1.0
    rate = successes / trials
    centre = (rate + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(rate * (1 - rate) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class EpisodeResult:
    seed: int
    success: bool
    steps: int
    instruction: str
    unreachable_steps: int  # steps whose action IK could not reach
    clamped_steps: int  # steps the safety envelope changed
    # Per task object (the task's `object_centres` order): how close any TCP came to it (m).
    closest_approach: list[float]
    refused_steps: int = 0  # steps whose non-finite action was refused (last safe command held)


@dataclass(frozen=True)
class EvalReport:
    task: str
    variant: str
    episodes: int
    success_rate: float
    ci95: tuple[float, float]
    latency_ms: float
    results_file: str
    videos: list[str]
    per_episode: list[EpisodeResult]
    refused_steps: int = 0  # over all episodes
    # Which policy was evaluated (None for stand-in policies without a head checkpoint).
    head_name: str | None = None
    head_folder: str | None = None
    extractor: str | None = None
    extractor_weights_sha256: str | None = None

    def summary(self) -> dict:
        return {
            "success_rate": self.success_rate,
            "ci95": list(self.ci95),
            "episodes": self.episodes,
            "latency_ms": self.latency_ms,
            "task": self.task,
            "variant": self.variant,
            "results_file": self.results_file,
            "videos": self.videos,
            "refused_steps": self.refused_steps,
            "head_name": self.head_name,
            "head_folder": self.head_folder,
            "extractor": self.extractor,
            "extractor_weights_sha256": self.extractor_weights_sha256,
        }


def policy_device(policy) -> str:
    return str(getattr(policy, "device", "cpu")).split(":")[0]


def policy_identity(policy) -> dict:
    """The head and extractor a policy runs, as EvalReport fields; stand-in policies (benchmark
    baselines, test doubles) may lack them."""
    extractor = getattr(policy.metadata, "extractor", None)
    folder = getattr(policy, "head_folder", None)
    return {
        "head_name": getattr(policy, "head_name", None),
        "head_folder": None if folder is None else str(folder),
        "extractor": None if extractor is None else extractor.name,
        "extractor_weights_sha256": None if extractor is None else extractor.weights_sha256,
    }


def check_counts(episodes: int, videos: int, max_steps: int, seed: int) -> None:
    """Refuse counts that would give a meaningless report (a negative success rate, a seed numpy refuses)."""
    for name, value, least in (("episodes", episodes, 1), ("videos", videos, 0), ("max_steps", max_steps, 1), ("seed", seed, 0)):
        if value < least:
            raise UniactError(f"evaluation: {name} must be at least {least}, got {value}")


def run_episode(env: SimEnv, policy: Policy, seed: int, max_steps: int, video: VideoWriter | None) -> EpisodeResult:
    observation = env.reset(seed)
    policy.reset()
    unreachable = clamped = refused = 0
    closest = np.full(len(env.episode.object_centres()), np.inf)

    def result_of(success: bool, steps: int) -> EpisodeResult:
        return EpisodeResult(seed, success, steps, env.instruction, unreachable, clamped, [round(float(d), 4) for d in closest], refused)

    for step in range(1, max_steps + 1):
        if video is not None:
            video.append(tile(list(observation.images.values())))
        action = policy.act({"images": observation.images, "proprio": observation.state, "instruction": env.instruction})
        result = env.step(action)
        observation = result.observation
        unreachable += not result.command.reachable
        clamped += result.command.clamped
        refused += result.command.refused
        tcps = np.stack([env.robot.frame_pose(arm.tcp_frame)[0] for arm in env.spec.arms])
        objects = np.stack(env.episode.object_centres())
        closest = np.minimum(closest, np.linalg.norm(objects[:, None] - tcps[None], axis=-1).min(axis=1))
        if result.success:
            return result_of(True, step)
    return result_of(False, max_steps)


@dataclass(frozen=True)
class _EpisodeJob:
    """What one evaluation process runs: the policy (inherited by fork, not pickled) in its env."""

    policy: Policy
    variant: str
    max_steps: int

    def env(self) -> SimEnv:
        return self.policy.workspace.sim_env(variant=self.variant, cameras=self.policy.metadata.head.cameras)

    def run(self, env: SimEnv, seed: int, video_path: str | None) -> tuple[EpisodeResult, list[float]]:
        """One episode and the policy's latencies in it (ms per step)."""
        before = len(self.policy.latencies_ms)
        video = VideoWriter(Path(video_path), self.policy.workspace.robot.control_rate_hz) if video_path else None
        with video if video is not None else contextlib.nullcontext():
            result = run_episode(env, self.policy, seed, self.max_steps, video)
        return result, self.policy.latencies_ms[before:]


# The job and env of an evaluation worker process: set before the pool forks, env built there.
_worker_job: _EpisodeJob | None = None
_worker_env: SimEnv | None = None


def _start_worker() -> None:
    torch.set_num_threads(1)  # as in the serial loop
    global _worker_env
    _worker_env = _worker_job.env()


def _run_in_worker(seed: int, video_path: str | None) -> tuple[EpisodeResult, list[float]]:
    return _worker_job.run(_worker_env, seed, video_path)


def _episode_results(job: _EpisodeJob, seeds: list[int], video_paths: list[str | None], workers: int):
    """(result, latencies) per episode, in seed order, from one process or `workers` forked ones."""
    if workers == 1:
        env = job.env()
        try:
            for seed, path in zip(seeds, video_paths):
                yield job.run(env, seed, path)
        finally:
            env.close()
        return
    global _worker_job
    _worker_job = job
    pool = forked_pool(workers, _start_worker)
    try:
        yield from pool.map(_run_in_worker, seeds, video_paths)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        _worker_job = None


def evaluate(
    policy: Policy,
    *,
    episodes: int | None = None,
    variant: str | None = None,
    seed: int | None = None,
    videos: int = 0,
    out: Path,
    max_steps: int | None = None,
    progress: bool = True,
    workers: int = 1,
) -> EvalReport:
    from tqdm.auto import tqdm

    workspace = policy.workspace
    workspace.require_kinematics("`uniact-adapt eval` (closed-loop rollouts in the simulator)")
    task = workspace.task
    episodes = task.episodes if episodes is None else episodes
    variant = variant or task.variant
    seed = task.seed if seed is None else seed
    max_steps = task.max_steps if max_steps is None else max_steps
    check_counts(episodes, videos, max_steps, seed)
    if workers < 1:
        raise UniactError(f"evaluation: workers must be at least 1, got {workers}")
    identity = policy_identity(policy)
    out = Path(out)
    named = [identity["head_name"]] if identity["head_name"] else []
    stem = "-".join(["eval", *named, task.task, variant, f"seed{seed}"])
    video_paths = [str(out / "videos" / f"{stem}-episode{index:03d}.mp4") if index < videos else None for index in range(episodes)]
    job = _EpisodeJob(policy, variant, max_steps)
    results, latencies, successes = [], [], 0
    threads = torch.get_num_threads()
    if policy_device(policy) == "cpu":
        # Batch-1 inference of small CNNs is per-op overhead: extra threads only contend with the
        # physics, the renderer and other processes (with torch's 2 threads a 2-core machine went
        # from 4.7 to 118 s per episode once other jobs loaded it).
        torch.set_num_threads(1)
    bar = tqdm(total=episodes, desc=f"eval {task.task} ({variant})", unit="episode", disable=not progress)
    try:
        for result, episode_latencies in _episode_results(job, [seed + i for i in range(episodes)], video_paths, min(workers, episodes)):
            results.append(result)
            latencies += episode_latencies
            successes += result.success
            bar.update(1)
            bar.set_postfix(success=f"{successes}/{len(results)}")
    finally:
        bar.close()
        torch.set_num_threads(threads)
    report = EvalReport(
        task=task.task,
        variant=variant,
        episodes=episodes,
        success_rate=successes / episodes,
        ci95=tuple(round(x, 4) for x in wilson_interval(successes, episodes)),
        latency_ms=round(float(np.mean(latencies)), 3) if latencies else 0.0,
        results_file=str(out / f"{stem}.json"),
        videos=[p for p in video_paths if p],
        per_episode=results,
        refused_steps=sum(r.refused_steps for r in results),
        **identity,
    )
    write_text_atomic(
        out / f"{stem}.json",
        json.dumps({**report.summary(), **policy.execution_settings, "per_episode": [asdict(r) for r in results]}, indent=2) + "\n",
    )
    return report
