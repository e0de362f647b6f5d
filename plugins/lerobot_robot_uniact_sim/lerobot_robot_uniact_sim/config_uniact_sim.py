"""The `uniact_sim` robot type's config: which workspace's scene, which seeds, how long an episode is."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.robots.config import RobotConfig


@RobotConfig.register_subclass("uniact_sim")
@dataclass
class UniactSimConfig(RobotConfig):
    # A folder `uniact-adapt new-robot` wrote (robot.yaml, task.yaml, ...), or the `workspace/`
    # folder of an exported policy.
    workspace: str = ""
    # The task variant (easy/hard) and the first episode's seed; default: task.yaml's.
    variant: str | None = None
    seed: int | None = None
    # Seconds per episode, the same as --dataset.episode_time_s: LeRobot's record loop ends an
    # episode by wall-clock time and tells the robot nothing, so the robot keeps the same clock.
    # Default: task.yaml's max_steps at the robot's control rate.
    episode_time_s: float | None = None
    # A JSON-lines file that gets one line per finished episode: seed, success, steps, refused steps.
    results: str | None = None
