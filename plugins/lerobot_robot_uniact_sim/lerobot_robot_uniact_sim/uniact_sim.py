"""A workspace's PyBullet scene driven as LeRobot drives hardware.

Observations and actions are those of a position-controlled arm: `<joint>.pos` for every arm joint
(rad), then one gripper opening per arm (`gripper.pos`, 0 closed, 1 open; `<arm>.gripper.pos` on
two-arm robots), the layout of the workspace's proprio, and one image per camera of robot.yaml.
An action is a joint command; it goes through the robot's safety envelope (joint limits, per-step
limit) as on `uniact-adapt eval`'s simulated robot, and a non-finite one is refused and the last
safe command held.

Episodes: the scene of seed `seed` at `connect()`, then of the next seed. LeRobot's record loop
tells a robot nothing when an episode ends; it ends one when `episode_time_s` of wall-clock time
have passed since the episode's loop began. The robot keeps the same clock from its episode's
first observation and starts the next scene at the first observation after that time (plus
SCENE_SWITCH_SLACK_S: the loop's last observation comes microseconds after its own clock's
check, the next episode's only after LeRobot has saved the episode). So give the robot and
`--dataset.episode_time_s` the same time, and `--dataset.reset_time_s=0` (lerobot 0.4.4's reset
phase never ends without a teleoperator). Each simulated step is one control tick whatever the
loop's rate: a loop slower than `--dataset.fps` gives an episode fewer steps, and its outcome says
how many. `reset()` starts a scene at once, for scripts that drive LeRobot's record loop episode
by episode. Each finished episode's outcome (did the task's goal hold at some step) is appended to
`results`.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from lerobot.robots.robot import Robot

from lerobot_robot_uniact_sim.config_uniact_sim import UniactSimConfig
from uniact_adapt.data.recording import state_names
from uniact_adapt.errors import UniactError
from uniact_adapt.interfaces.joint import AbsoluteJoint
from uniact_adapt.interfaces.robot_interface import BIMANUAL_PREFIX
from uniact_adapt.sim.env import SimEnv
from uniact_adapt.workspace import Workspace, load_workspace

logger = logging.getLogger(__name__)

POSITION_SUFFIX = ".pos"
SCENE_SWITCH_SLACK_S = 0.002


@dataclass(frozen=True)
class EpisodeOutcome:
    seed: int
    success: bool
    success_step: int | None  # the first step after which the task's goal held
    steps: int  # actions sent in the episode
    refused_steps: int  # non-finite actions refused (the last safe command held)
    # Mean time from get_observation's return to send_action's call: what the caller (LeRobot's
    # loop and the policy) spends per step.
    latency_ms: float | None


class UniactSim(Robot):
    config_class = UniactSimConfig
    name = "uniact_sim"

    def __init__(self, config: UniactSimConfig):
        super().__init__(config)
        self.config = config
        if not config.workspace:
            raise UniactError("uniact_sim: give the workspace folder, --robot.workspace=DIR")
        self.workspace: Workspace = load_workspace(Path(config.workspace))
        self.workspace.require_kinematics("the uniact_sim robot (a simulated scene)")
        task = self.workspace.task
        self.variant = config.variant or task.variant
        rate = self.workspace.robot.control_rate_hz
        self.episode_time_s = task.max_steps / rate if config.episode_time_s is None else config.episode_time_s
        if self.episode_time_s <= 0:
            raise UniactError(f"uniact_sim: episode_time_s must be positive, got {self.episode_time_s}")
        self.next_seed = task.seed if config.seed is None else config.seed
        # LeRobot sizes its image writers by the robot's cameras.
        self.cameras = {camera.name: camera for camera in self.workspace.robot.cameras}
        self._names = [name + POSITION_SUFFIX for name in state_names(self.workspace.robot)]
        self.env: SimEnv | None = None
        self.outcomes: list[EpisodeOutcome] = []
        self._observation = None
        self._seed = self._steps = self._refused = 0
        self._success_step: int | None = None
        self._episode_started_at: float | None = None  # the episode's first observation
        self._latencies_ms: list[float] = []  # the episode's, per step
        self._observed_at: float | None = None

    @cached_property
    def observation_features(self) -> dict:
        return {**dict.fromkeys(self._names, float), **{name: (c.height, c.width, 3) for name, c in self.cameras.items()}}

    @cached_property
    def action_features(self) -> dict:
        return dict.fromkeys(self._names, float)

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """A simulated arm needs no calibration."""

    def configure(self) -> None:
        """Nothing to configure: the workspace's files say everything."""

    def connect(self, calibrate: bool = True) -> None:
        if self.env is not None:
            raise UniactError("uniact_sim: already connected")
        arms = len(self.workspace.robot.arms)
        joint_command = (BIMANUAL_PREFIX if arms > 1 else "") + AbsoluteJoint.name
        self.env = self.workspace.sim_env(variant=self.variant, interface=joint_command)
        rate = self.workspace.robot.control_rate_hz
        logger.info(
            "uniact_sim: %s, %s %s, %g s per episode (%d control steps at %g Hz): record with --dataset.fps=%g "
            "--dataset.episode_time_s=%g --dataset.reset_time_s=0",
            self.workspace.robot.name,
            self.workspace.task.task,
            self.variant,
            self.episode_time_s,
            round(self.episode_time_s * rate),
            rate,
            rate,
            self.episode_time_s,
        )
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """End the episode under way (its outcome recorded) and start the scene of `seed`, by default the next seed."""
        self._require_connected()
        self._finish_episode()
        self._seed = self.next_seed if seed is None else seed
        self.next_seed = self._seed + 1
        self._observation = self.env.reset(self._seed)
        self._steps = self._refused = 0
        self._success_step = self._episode_started_at = None
        self._latencies_ms = []

    def get_observation(self) -> dict:
        self._require_connected()
        now = time.perf_counter()
        if self._episode_started_at is not None and now - self._episode_started_at >= self.episode_time_s + SCENE_SWITCH_SLACK_S:
            self.reset()
        if self._episode_started_at is None:
            self._episode_started_at = now
        observation = self._observation
        values = dict(zip(self._names, (float(v) for v in observation.state)))
        self._observed_at = time.perf_counter()
        return {**values, **observation.images}

    def send_action(self, action: dict) -> dict:
        self._require_connected()
        if self._observed_at is not None:
            self._latencies_ms.append((time.perf_counter() - self._observed_at) * 1000)
            self._observed_at = None
        missing = [name for name in self._names if name not in action]
        if missing:
            raise UniactError(f"uniact_sim: the action lacks {', '.join(missing)}; it needs {', '.join(self._names)}")
        vector = np.array([float(action[name]) for name in self._names])
        result = self.env.step(vector)
        self._steps += 1
        self._refused += result.command.refused
        if result.success and self._success_step is None:
            self._success_step = self._steps
        self._observation = result.observation
        sent = np.concatenate([result.command.q, result.command.gripper])
        return dict(zip(self._names, (float(v) for v in sent)))

    def disconnect(self) -> None:
        if self.env is None:
            return
        self._finish_episode()
        self.env.close()
        self.env = None

    def _finish_episode(self) -> None:
        """Record the episode under way, if it sent any action."""
        if self._steps == 0:
            return
        latency = round(float(np.mean(self._latencies_ms)), 3) if self._latencies_ms else None
        outcome = EpisodeOutcome(self._seed, self._success_step is not None, self._success_step, self._steps, self._refused, latency)
        self.outcomes.append(outcome)
        self._steps = 0  # recorded: a reconnect's reset does not record it again
        if self.config.results:
            with open(self.config.results, "a") as file:
                file.write(json.dumps(asdict(outcome)) + "\n")

    def _require_connected(self) -> None:
        if self.env is None:
            raise UniactError("uniact_sim: not connected; call connect() first")
