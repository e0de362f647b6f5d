"""`uniact-adapt play`: steer a robot in simulation by choosing its universal actions.

Each listed code is decoded by the head for `steps_per_code` control steps in the workspace's
scene (from task.yaml's seed, or --seed), in place of the code the extractor would pick: the
paper's claim that a person can control a robot through universal actions, without kinematics.
The head still reads its vision features and proprio. Writes a video of the cameras the head
reads and returns, per code, where the TCP went in the robot's base frame.
"""

from __future__ import annotations

import contextlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.codebook import NUM_CODES
from uniact_adapt.policy import Policy
from uniact_adapt.sim.video import VideoWriter, tile


def parse_codes(text: str) -> list[int]:
    """'17,17,42' → [17, 17, 42], refusing what is not a code of the 256."""
    codes = []
    for part in (p.strip() for p in text.split(",")):
        if not part.isdigit() or not 0 <= int(part) < NUM_CODES:
            raise UniactError(f"--codes: {part!r} is not a universal action; codes are 0 to {NUM_CODES - 1}, comma-separated")
        codes.append(int(part))
    if not codes:
        raise UniactError("--codes: give at least one code")
    return codes


@dataclass(frozen=True)
class CodeStep:
    code: int
    tcp_start: list[float]  # in the first arm's base frame (m)
    tcp_end: list[float]
    gripper_end: float  # the first arm's opening after the code's steps (0 closed, 1 open)


@dataclass(frozen=True)
class PlayReport:
    head: str
    seed: int
    steps: int
    video: str | None
    codes: list[CodeStep]

    def to_json(self) -> dict:
        return asdict(self)


def play_codes(
    policy: Policy, codes: list[int], *, seed: int | None = None, steps_per_code: int = 1, video: Path | None = None
) -> PlayReport:
    if not policy.metadata.universal_action:
        raise UniactError(f"head {policy.head_name!r} was trained with --no-universal-action: it ignores u*, so codes cannot steer it")
    if steps_per_code < 1:
        raise UniactError(f"--steps-per-code must be at least 1, got {steps_per_code}")
    workspace = policy.workspace
    env = workspace.sim_env(cameras=policy.metadata.head.cameras)
    seed = workspace.task.seed if seed is None else seed
    arm = env.spec.arms[0]
    first_gripper = sum(a.dof for a in env.spec.arms)  # proprio: every arm's joints, then the openings
    try:
        observation = env.reset(seed)
        policy.reset()

        def tcp_in_base() -> list[float]:
            base_position, base_rotation = env.robot.frame_pose(arm.base_frame)
            tcp = env.robot.frame_pose(arm.tcp_frame)[0]
            return [round(float(v), 4) for v in np.asarray(base_rotation).T @ (np.asarray(tcp) - np.asarray(base_position))]

        steps, writer = [], VideoWriter(video, workspace.robot.control_rate_hz) if video is not None else None
        with writer if writer is not None else contextlib.nullcontext():
            for code in codes:
                start = tcp_in_base()
                for _ in range(steps_per_code):
                    if writer is not None:
                        writer.append(tile(list(observation.images.values())))
                    action = policy.act({"images": observation.images, "proprio": observation.state, "instruction": env.instruction}, code)
                    observation = env.step(action).observation
                steps.append(CodeStep(code, start, tcp_in_base(), round(float(observation.state[first_gripper]), 4)))
    finally:
        env.close()
    return PlayReport(policy.head_name or "", seed, len(codes) * steps_per_code, str(video) if video is not None else None, steps)
