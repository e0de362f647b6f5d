"""`uniact-adapt collect`: expert demonstrations of a workspace's task, recorded as a LeRobot dataset.

Attempt k simulates seed `seed + k` with the task's scripted expert; only successful episodes
are kept (unless `keep_failures`), in attempt order, until the dataset holds the requested
number. Worker processes simulate and render attempts in parallel and send the episodes back as
arrays; the parent alone writes the dataset, in attempt order, so the result does not depend on
the number of workers. The dataset is committed every `commit_every` kept episodes and always
loads (see `uniact_adapt.data.recording`); `resume` continues after the last committed episode
and, since an attempt depends only on its seed, produces what an uninterrupted run would have.
One run at a time writes a dataset: it holds the lock `.<name>.lock` beside the folder (a second
run is refused, naming the first's pid), since each would delete the other's staging copy.

With `dart_noise` (DART, Laskey et al. 2017) the executed joint commands are the expert's plus a
smooth random offset, while the recorded actions stay the expert's own: the dataset then shows
states off the expert's path labelled with the way back to it, which a policy needs once its own
errors take it there. The level is in metres at the TCP, so one value suits arms of any size;
the offset fades out while the gripper closes or opens, where the expert needs its own precision.
The noise is a pure function of the seed, like the rest of an attempt.
"""

from __future__ import annotations

import itertools
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pydantic
from tqdm import tqdm

from uniact_adapt.config import StrictModel
from uniact_adapt.data.recording import DatasetInfo, DatasetWriter, EpisodeRecord, dataset_features, read_info, recover
from uniact_adapt.errors import UniactError
from uniact_adapt.locking import exclusive
from uniact_adapt.processes import forked_pool
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.sim.env import SimEnv
from uniact_adapt.sim.scene import SceneConfig
from uniact_adapt.sim.video import VideoWriter, tile
from uniact_adapt.sim.waypoints import ExpertCommand
from uniact_adapt.workspace import Workspace, load_workspace

# Demonstrations use seeds from 0; evaluation starts at task.yaml's seed (100000 by default), so
# a policy is never evaluated on the scenes it was trained on.
DEFAULT_SEED = 0


class CollectConfig(StrictModel):
    """What to collect. An option left None takes the resumed dataset's value, else the default:
    task, variant and DART noise from the workspace's task.yaml, seed DEFAULT_SEED, every camera,
    no randomization, only successful episodes kept."""

    episodes: pydantic.PositiveInt
    task: str | None = None
    variant: str | None = None
    seed: int | None = None
    # Cameras to record; only these are rendered.
    cameras: list[str] | None = None
    scene: SceneConfig | None = None
    keep_failures: bool | None = None
    # DART: how far (m, root mean square at the TCP) the executed arm commands stray from the
    # expert's; 0 executes the expert as it is.
    dart_noise: pydantic.NonNegativeFloat | None = None
    workers: pydantic.PositiveInt = 1
    # Kept episodes per commit: what an interruption can lose at most.
    commit_every: pydantic.PositiveInt = 10


@dataclass(frozen=True)
class CollectReport:
    dataset: Path
    episodes: int  # episodes in the dataset now
    new_episodes: int  # of which this run added
    attempts: int  # expert attempts the dataset's episodes took, over all runs
    failures: int  # failed attempts among them
    seconds: float  # this run
    video: Path | None

    @property
    def success_rate(self) -> float:
        """The expert's success rate over the attempts."""
        return (self.attempts - self.failures) / self.attempts if self.attempts else 0.0

    def to_json(self) -> dict:
        return {
            "dataset": str(self.dataset),
            "episodes": self.episodes,
            "new_episodes": self.new_episodes,
            "attempts": self.attempts,
            "failures": self.failures,
            "success_rate": round(self.success_rate, 4),
            "seconds": round(self.seconds, 2),
            "video": str(self.video) if self.video else None,
        }


# How long a DART offset persists (s): long enough for the arm to follow it off the expert's
# path, where white noise at the control rate would be filtered out by the joint controllers.
DART_CORRELATION_SECONDS = 0.5
# After the gripper command stops changing, the offset comes back linearly over this long (s).
DART_REGAIN_SECONDS = 0.5
# The noise stream's key beside the seed (scene and task draw from SeedSequence(seed) itself).
_DART_STREAM = 7


def dart_joint_stds(kinematics: RobotKinematics, home: np.ndarray, tcp_noise: float) -> np.ndarray:
    """Per arm joint (arms concatenated), the offset's standard deviation that moves each arm's TCP
    by `tcp_noise` (m, root mean square) at home: the same level in metres on arms of any size."""
    stds, start = [], 0
    for arm in kinematics.arms:
        q = home[start : start + arm.arm.dof]
        stds.append(np.full(arm.arm.dof, tcp_noise / arm.tcp_lever(q)))
        start += arm.arm.dof
    return np.concatenate(stds)


def dart_offsets(seed: int, stds: np.ndarray, rate_hz: float) -> Iterator[np.ndarray]:
    """Joint offsets, one array per tick: a stationary Ornstein-Uhlenbeck process with these
    per-joint standard deviations and correlation time DART_CORRELATION_SECONDS, a pure function
    of the seed."""
    rng = np.random.default_rng([seed, _DART_STREAM])
    keep = float(np.exp(-1.0 / (DART_CORRELATION_SECONDS * rate_hz)))
    offset = rng.normal(0.0, 1.0, len(stds)) * stds
    while True:
        yield offset
        offset = keep * offset + np.sqrt(1.0 - keep**2) * rng.normal(0.0, 1.0, len(stds)) * stds


class GripperGate:
    """The share of the DART offset to apply: 0 on a tick whose gripper command differs from the
    last one's, back to 1 linearly over DART_REGAIN_SECONDS once the command holds still."""

    def __init__(self, rate_hz: float):
        self.regain_ticks = max(1.0, DART_REGAIN_SECONDS * rate_hz)
        self.last: np.ndarray | None = None
        self.still_ticks = self.regain_ticks

    def share(self, gripper: np.ndarray) -> float:
        moving = self.last is not None and not np.array_equal(gripper, self.last)
        self.still_ticks = 0.0 if moving else self.still_ticks + 1.0
        self.last = np.array(gripper, dtype=float)
        return min(1.0, self.still_ticks / self.regain_ticks)


def rollout_expert(env: SimEnv, seed: int, dart_noise: float = 0.0) -> EpisodeRecord:
    """One expert episode: each tick the expert's joint command is turned into an action of the
    env's interface (relative to the command in force) and executed through the interface. With
    `dart_noise` the executed command is the expert's plus `dart_offsets`, gated by `GripperGate`
    (the gripper's own command is not perturbed), and the recorded action is still the expert's,
    from the command in force."""
    observation = env.reset(seed)
    start = env.q_commanded
    images = {name: [] for name in observation.images}
    pixels = {name: [] for name in observation.pixels}
    state, tcp, q_commanded, gripper, actions, expert_q, expert_gripper = [], [], [], [], [], [], []
    success = False
    rate = env.spec.control_rate_hz
    offsets = dart_offsets(seed, dart_joint_stds(env.kinematics, env.home, dart_noise), rate) if dart_noise else None
    gate = GripperGate(rate)
    # The expert is drawn lazily: a task's expert may look at the scene as the episode goes.
    for command in env.expert():
        for name, image in observation.images.items():
            images[name].append(image)
        for name, slots in observation.pixels.items():
            pixels[name].append(slots.reshape(-1))
        state.append(observation.state)
        tcp.append(observation.tcp_pose)
        action = env.action_for(command)
        if offsets is None:
            executed = action
        else:
            offset = next(offsets) * gate.share(command.gripper)
            executed = env.action_for(ExpertCommand(q=command.q + offset, gripper=command.gripper))
            expert_q.append(command.q)
            expert_gripper.append(command.gripper)
        result = env.step(executed)
        actions.append(action)
        q_commanded.append(result.command.q)
        gripper.append(result.command.gripper)
        observation, success = result.observation, result.success
    return EpisodeRecord(
        seed=seed,
        instruction=env.instruction,
        success=success,
        start_joints=start,
        images={name: np.stack(frames) for name, frames in images.items()},
        pixels={name: np.stack(rows) for name, rows in pixels.items()},
        state=np.stack(state),
        tcp_pose=np.stack(tcp),
        commanded_joints=np.stack(q_commanded),
        commanded_gripper=np.stack(gripper),
        action=np.stack(actions),
        expert_joints=np.stack(expert_q) if expert_q else None,
        expert_gripper=np.stack(expert_gripper) if expert_gripper else None,
    )


@dataclass(frozen=True)
class _EnvRecipe:
    """What a worker process needs to build its own environment (picklable)."""

    workspace: Path
    task: str
    variant: str
    cameras: list[str]
    scene: SceneConfig
    dart_noise: float

    def build(self) -> SimEnv:
        return load_workspace(self.workspace).sim_env(self.task, self.variant, cameras=self.cameras, scene_config=self.scene)


# One environment per worker process, built once by the pool initializer.
_worker_env: SimEnv | None = None


def _start_worker(recipe: _EnvRecipe) -> None:
    global _worker_env
    _worker_env = recipe.build()


def _simulate(seed: int, dart_noise: float) -> EpisodeRecord:
    return rollout_expert(_worker_env, seed, dart_noise)


def expert_episodes(recipe: _EnvRecipe, seeds: Iterator[int], workers: int) -> Iterator[EpisodeRecord]:
    """Expert episodes for the seeds, in order. With several workers, at most two attempts per
    worker are in flight, which bounds the memory held by finished but unconsumed episodes."""
    if workers == 1:
        env = recipe.build()
        try:
            for seed in seeds:
                yield rollout_expert(env, seed, recipe.dart_noise)
        finally:
            env.close()
        return
    pool = forked_pool(workers, _start_worker, (recipe,))
    try:
        in_flight = deque()
        for seed in seeds:
            in_flight.append(pool.submit(_simulate, seed, recipe.dart_noise))
            if len(in_flight) >= 2 * workers:
                yield in_flight.popleft().result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _attempts_done(info: DatasetInfo) -> tuple[int, int]:
    """(attempts, failures) behind a dataset's episodes. Failed attempts after the last kept
    episode were not recorded; a resumed run repeats them (same seeds, same outcome)."""
    if not info.episodes:
        return 0, 0
    attempts = info.episodes[-1].seed - info.seed + 1
    kept_failures = sum(not e.success for e in info.episodes)
    return attempts, kept_failures if info.keep_failures else attempts - len(info.episodes)


def _recording(workspace: Workspace, out: Path, config: CollectConfig, existing: DatasetInfo | None) -> DatasetInfo:
    """What this run records: each option as given, else the resumed dataset's, else the default."""

    def pick(given, field: str, default):
        if given is not None:
            return given
        return getattr(existing, field) if existing else default

    return DatasetInfo(
        repo_id=existing.repo_id if existing else f"uniact-adapt/{out.name}",
        robot=workspace.robot,
        interface=workspace.robot.interface,
        task=pick(config.task, "task", workspace.task.task),
        variant=pick(config.variant, "variant", workspace.task.variant),
        cameras=pick(config.cameras, "cameras", workspace.robot.camera_names),
        seed=pick(config.seed, "seed", DEFAULT_SEED),
        scene=pick(config.scene, "scene", SceneConfig()),
        keep_failures=pick(config.keep_failures, "keep_failures", False),
        dart_noise=pick(config.dart_noise, "dart_noise", workspace.task.dart_noise),
    )


def _check_same_recording(existing: DatasetInfo, requested: DatasetInfo, root: Path) -> None:
    for field in ("interface", "task", "variant", "cameras", "seed", "scene", "keep_failures", "dart_noise"):
        old, new = getattr(existing, field), getattr(requested, field)
        if old != new:
            raise UniactError(f"cannot resume {root}: it was recorded with {field} {_show(old)}, this run asks for {_show(new)}")
    if existing.robot != requested.robot:
        raise UniactError(
            f"cannot resume {root}: it was recorded with a different robot spec ({existing.robot.name}); collect into a new folder"
        )


def _show(value) -> str:
    return repr(value.model_dump() if isinstance(value, StrictModel) else value)


def collect(
    workspace: Workspace,
    out: Path,
    config: CollectConfig,
    *,
    resume: bool = False,
    video: Path | None = None,
    progress: bool = True,
) -> CollectReport:
    """Collect until the dataset at `out` holds `config.episodes` episodes."""
    workspace.require_kinematics("`uniact-adapt collect` (the scripted expert in the simulator)")
    out = Path(out)
    with exclusive(out.with_name(f".{out.name}.lock"), f"dataset {out}"):
        return _collect(workspace, out, config, resume, video, progress)


def _collect(workspace: Workspace, out: Path, config: CollectConfig, resume: bool, video: Path | None, progress: bool) -> CollectReport:
    started = time.monotonic()
    recover(out)
    existing = read_info(out) if resume and out.exists() else None
    requested = _recording(workspace, out, config, existing)
    if existing:
        _check_same_recording(existing, requested, out)
    recipe = _EnvRecipe(workspace.root, requested.task, requested.variant, requested.cameras, requested.scene, requested.dart_noise)
    # Building one environment checks task, robot, variant and cameras before anything is written.
    recipe.build().close()
    features = dataset_features(workspace.robot, workspace.interface(), requested.cameras, expert=requested.dart_noise > 0)
    writer = DatasetWriter.open(out, requested, features, workspace.urdf_path, resume=resume)
    attempts, failures = _attempts_done(writer.info)
    already = writer.episodes
    # A broken expert should stop the run, not loop: more failures than wanted episodes, or with
    # DART noise, which makes an expert that succeeds half the time a useful one, three times that.
    max_failures = max(10, config.episodes) * (3 if requested.dart_noise else 1)
    video_writer = VideoWriter(video, workspace.robot.control_rate_hz) if video else None
    bar = tqdm(total=config.episodes, initial=already, desc="collect", unit="episode", disable=not progress)
    try:
        if writer.episodes < config.episodes:
            for record in expert_episodes(recipe, itertools.count(requested.seed + attempts), config.workers):
                attempts += 1
                failures += not record.success
                if record.success or requested.keep_failures:
                    writer.add(record)
                    bar.update(1)
                    if video_writer:
                        for t in range(record.length):
                            video_writer.append(tile([record.images[name][t] for name in requested.cameras]))
                bar.set_postfix(failures=failures)
                if writer.episodes >= config.episodes:
                    break
                if writer.uncommitted >= config.commit_every:
                    writer.commit()
                if failures > max_failures:
                    writer.commit()
                    raise UniactError(
                        f"the {requested.task} expert failed {failures} of {attempts} attempts on {workspace.robot.name}; "
                        f"{writer.episodes} episodes were kept in {out}"
                    )
        writer.commit()
    except BaseException:
        writer.discard()
        if video_writer:
            video_writer.abort()
        raise
    finally:
        bar.close()
    if video_writer:
        video_writer.close()
    return CollectReport(
        dataset=out,
        episodes=writer.episodes,
        new_episodes=writer.episodes - already,
        attempts=attempts,
        failures=failures,
        seconds=time.monotonic() - started,
        video=video if video_writer and video_writer.frames else None,
    )
