"""`uniact-adapt play`: steer a robot in simulation by choosing its universal actions.

Each code, listed or typed (play_interactive), is decoded by the head for `steps_per_code`
control steps in the workspace's scene (from task.yaml's seed, or --seed), in place of the code
the extractor would pick: the paper's claim that a person can control a robot through universal
actions, without kinematics. The head still reads its vision features and proprio. Writes a
video of the cameras the head reads and returns, per code, where the TCP went in the robot's base
frame.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.codebook import NUM_CODES
from uniact_adapt.heads.checkpoint import list_heads
from uniact_adapt.policy import Policy
from uniact_adapt.scaffold import new_robot
from uniact_adapt.sim.video import VideoWriter, tile
from uniact_adapt.workspace import ROBOT_FILE


def parse_codes(text: str, allow_all: bool = False) -> list[int]:
    """'17,17,42' → [17, 17, 42] (with `allow_all`, 'all' → every code), refusing what is not a code of the 256."""
    if allow_all and text.strip() == "all":
        return list(range(NUM_CODES))
    codes = []
    for part in (p.strip() for p in text.split(",")):
        if not part.isdecimal() or not 0 <= int(part) < NUM_CODES:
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


def _check_steerable(policy: Policy, steps_per_code: int) -> None:
    if not policy.metadata.universal_action:
        raise UniactError(f"head {policy.head_name!r} was trained with --no-universal-action: it ignores u*, so codes cannot steer it")
    if steps_per_code < 1:
        raise UniactError(f"--steps-per-code must be at least 1, got {steps_per_code}")


class CodePlayer:
    """One scene, reset at `seed`, played code by code: each code is decoded by the head for
    `steps_per_code` control steps. The loop that `--codes`, `--interactive` and `explore` share."""

    def __init__(self, policy: Policy, env, seed: int, steps_per_code: int, writer: VideoWriter | None = None):
        self.policy, self.env, self.seed, self.steps_per_code, self.writer = policy, env, seed, steps_per_code, writer
        self.steps: list[CodeStep] = []
        self._arm = env.spec.arms[0]
        self._first_gripper = env.interface.proprio_gripper_columns[0]
        self.observation = env.reset(seed)
        policy.reset()

    def tcp_in_base(self) -> list[float]:
        base_position, base_rotation = self.env.robot.frame_pose(self._arm.base_frame)
        tcp = self.env.robot.frame_pose(self._arm.tcp_frame)[0]
        return [round(float(v), 4) for v in np.asarray(base_rotation).T @ (np.asarray(tcp) - np.asarray(base_position))]

    def gripper(self) -> float:
        return round(float(self.observation.state[self._first_gripper]), 4)

    def view(self) -> np.ndarray:
        """The cameras the head reads, side by side."""
        return tile(list(self.observation.images.values()))

    def play(self, code: int) -> CodeStep:
        start = self.tcp_in_base()
        for _ in range(self.steps_per_code):
            if self.writer is not None:
                self.writer.append(self.view())
            inputs = {"images": self.observation.images, "proprio": self.observation.state, "instruction": self.env.instruction}
            self.observation = self.env.step(self.policy.act(inputs, code)).observation
        self.steps.append(CodeStep(code, start, self.tcp_in_base(), self.gripper()))
        return self.steps[-1]

    def report(self) -> PlayReport:
        video = str(self.writer.path) if self.writer is not None and self.writer.frames else None  # no frame, no file
        return PlayReport(self.policy.head_name or "", self.seed, len(self.steps) * self.steps_per_code, video, list(self.steps))


@contextlib.contextmanager
def playing(policy: Policy, *, seed: int | None = None, steps_per_code: int = 1, video: Path | None = None) -> Iterator[CodePlayer]:
    """A CodePlayer in the head's scene (task.yaml's seed unless `seed`) writing `video`; the video
    is in place once the block ends without an error."""
    _check_steerable(policy, steps_per_code)
    workspace = policy.workspace
    env = workspace.sim_env(cameras=policy.metadata.head.cameras)
    try:
        writer = VideoWriter(video, workspace.robot.control_rate_hz) if video is not None else None
        with writer if writer is not None else contextlib.nullcontext():
            yield CodePlayer(policy, env, workspace.task.seed if seed is None else seed, steps_per_code, writer)
    finally:
        env.close()


def play_codes(
    policy: Policy, codes: list[int], *, seed: int | None = None, steps_per_code: int = 1, video: Path | None = None
) -> PlayReport:
    with playing(policy, seed=seed, steps_per_code=steps_per_code, video=video) as player:
        for code in codes:
            player.play(code)
    return player.report()


def write_png(image: np.ndarray, path: Path) -> str:
    from PIL import Image

    from uniact_adapt.config import write_file_atomic

    write_file_atomic(path, lambda tmp: Image.fromarray(image).save(tmp, format="PNG"))
    return str(path)


def robot_policies(robots: list[str], heads: Path, workspaces: Path) -> list[Policy]:
    """A policy per template robot from the first `ROBOT_INTERFACE` head of `heads` (uniact-mini's
    pretraining heads, say), its workspace written by `new-robot` under `workspaces` once."""
    available = list_heads(heads)
    policies = []
    for robot in robots:
        names = [name for name in available if name.startswith(f"{robot}_")]
        if not names:
            raise UniactError(f"--robots: {heads} holds no head of robot {robot!r}; it holds {', '.join(available) or 'none'}")
        workspace = Path(workspaces) / names[0]
        if not (workspace / ROBOT_FILE).is_file():
            new_robot(robot, interface=names[0].removeprefix(f"{robot}_"), out=workspace)
        policies.append(Policy.load(workspace, heads, head_name=names[0]))
    return policies


# A displacement shorter than this (m) has no direction to compare.
MIN_DISPLACEMENT = 0.005


def direction_angle_deg(a: np.ndarray, b: np.ndarray) -> float | None:
    """The angle between two displacements; None when either barely moved (no direction)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if np.linalg.norm(a) < MIN_DISPLACEMENT or np.linalg.norm(b) < MIN_DISPLACEMENT:
        return None
    cosine = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


@dataclass(frozen=True)
class ExploreReport:
    robots: list[str]  # the heads, one column each
    codes: list[int]
    steps_per_code: int
    seed: int
    angle_deg: float
    displacement: dict[str, dict[str, list[float]]]  # code → head → TCP displacement in the head's arm base frame (m)
    consistent: dict[str, bool]  # code → every two robots' directions within angle_deg (all moved)
    consistent_fraction: float
    contact_sheet: str | None

    def to_json(self) -> dict:
        return asdict(self)


def explore_codes(
    policies: list[Policy],
    codes: list[int],
    *,
    steps_per_code: int = 10,
    seed: int | None = None,
    angle_deg: float = 45.0,
    out: Path | None = None,
) -> ExploreReport:
    """Each code held for `steps_per_code` steps from the same start (each robot's scene at `seed`),
    on every policy's robot: where each TCP went, whether the directions agree, and a contact sheet
    (`out/contact-sheet.png`: one row per code, one column per robot, the last frame's first camera)."""
    if len(policies) < 2:
        raise UniactError("explore compares codes across robots: give at least two")
    for policy in policies:
        _check_steerable(policy, steps_per_code)
    seed = policies[0].workspace.task.seed if seed is None else seed
    displacement: dict[str, dict[str, list[float]]] = {str(code): {} for code in codes}
    frames: dict[tuple[int, str], np.ndarray] = {}
    names = [policy.head_name or policy.workspace.robot.name for policy in policies]
    for name, policy in zip(names, policies):
        env = policy.workspace.sim_env(cameras=policy.metadata.head.cameras)
        try:
            for code in codes:
                player = CodePlayer(policy, env, seed, steps_per_code)
                step = player.play(code)
                displacement[str(code)][name] = [round(e - s, 4) for s, e in zip(step.tcp_start, step.tcp_end)]
                frames[(code, name)] = next(iter(player.observation.images.values()))
        finally:
            env.close()
    consistent = {}
    for code, moved in displacement.items():
        vectors = list(moved.values())
        angles = [direction_angle_deg(a, b) for i, a in enumerate(vectors) for b in vectors[i + 1 :]]
        consistent[code] = all(angle is not None and angle <= angle_deg for angle in angles)
    sheet = _contact_sheet(frames, codes, names, Path(out) / "contact-sheet.png") if out is not None else None
    fraction = sum(consistent.values()) / len(consistent)
    return ExploreReport(names, codes, steps_per_code, seed, angle_deg, displacement, consistent, fraction, sheet)


def _contact_sheet(frames: dict[tuple[int, str], np.ndarray], codes: list[int], names: list[str], path: Path) -> str:
    height = max(frame.shape[0] for frame in frames.values())
    width = max(frame.shape[1] for frame in frames.values())
    sheet = np.zeros((height * len(codes), width * len(names), 3), dtype=np.uint8)
    for row, code in enumerate(codes):
        for column, name in enumerate(names):
            frame = frames[(code, name)]
            sheet[row * height : row * height + frame.shape[0], column * width : column * width + frame.shape[1]] = frame
    return write_png(sheet, path)
