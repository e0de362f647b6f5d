"""`uniact-adapt check WORKSPACE`: can this robot do its task, and if not, what to change.

The first command after `new-robot`. It measures, without training anything:
- per arm, the gripper (kind, open and closed joint positions, the opening by forward kinematics:
  closed is 0 mm by definition), the top-down object region computed from the arm's geometry and
  its reach, the region in use (task.yaml's `object_region` when set), and the share of a grid of
  that region the expert's straight top-down paths from home reach (`reach.top_down_success`);
- per camera, the first episode's reset scene as `check-<camera>.png` with the region in use
  drawn on the table, so the user sees whether the objects will be in view;
- per task, `ok` or the reason it refuses the robot, in numbers;
- for the workspace's own task, the scripted expert's success over seeds 0..N-1 (not rendered),
  as it is and under task.yaml's DART noise (what `collect` will keep);
- advice: which field of robot.yaml or task.yaml to change for each shortfall.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from tqdm import tqdm

from uniact_adapt.collect import rollout_expert
from uniact_adapt.config import write_file_atomic
from uniact_adapt.robot.gripper import gripper_kind
from uniact_adapt.robot.urdf import read_urdf
from uniact_adapt.sim.env import WORLD_POSE, SimEnv, robot_geometry
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Camera, Scene, SceneConfig
from uniact_adapt.sim.tasks import get_task, task_names
from uniact_adapt.sim.tasks.reach import RobotGeometry, top_down_success
from uniact_adapt.sim.tasks.tabletop import Region
from uniact_adapt.workspace import ROBOT_FILE, TASK_FILE, Workspace

OK = "ok"
# The expert must succeed this often for its demonstrations to be worth training on (the exit
# status of `uniact-adapt check` says whether it does).
EXPERT_TARGET = 0.9
# Under DART noise, the share of expert attempts below which `check` advises a lower noise level.
DART_TARGET = 0.5
# Outline colours of the arms' regions in the PNGs (pure colours the renderer's shaded scene lacks).
REGION_COLOURS = ((255, 0, 255), (0, 255, 255))
REGION_LINE_WIDTH = 2


@dataclass(frozen=True)
class GripperCheck:
    kind: str
    joints: list[str]
    open: list[float]
    closed: list[float]
    opening_mm: float  # by forward kinematics, from closed (0 mm) to open

    def to_json(self) -> dict:
        return {"kind": self.kind, "joints": self.joints, "open": self.open, "closed": self.closed, "opening_mm": round(self.opening_mm, 1)}


@dataclass(frozen=True)
class ArmCheck:
    name: str
    gripper: GripperCheck | None
    computed_region: Region | None  # from the arm's geometry
    reach: float  # farthest horizontal TCP distance from the base served top-down (m)
    region: Region | None  # the one tasks use
    region_source: str | None  # "task.yaml" (object_region) or "computed"; None without a region
    ik_tried: int  # grid goals over `region` (0 without one)
    ik_failed: tuple[tuple[float, float, float], ...]  # (x, y, yaw turn in degrees) not reached

    @property
    def ik_success(self) -> float | None:
        return (self.ik_tried - len(self.ik_failed)) / self.ik_tried if self.ik_tried else None

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "gripper": self.gripper.to_json() if self.gripper else None,
            "computed_region": _region_json(self.computed_region),
            "reach": self.reach,
            "region": _region_json(self.region),
            "region_source": self.region_source,
            "ik_success": None if self.ik_success is None else round(self.ik_success, 4),
            "ik_tried": self.ik_tried,
            "ik_failed": [list(goal) for goal in self.ik_failed],
        }


@dataclass(frozen=True)
class ExpertCheck:
    task: str
    variant: str
    seeds: int
    failed_seeds: list[int]
    # task.yaml's DART noise (m), and the seeds whose expert fails under it (measured when > 0).
    dart_noise: float = 0.0
    dart_failed_seeds: list[int] = field(default_factory=list)

    @property
    def successes(self) -> int:
        return self.seeds - len(self.failed_seeds)

    @property
    def success_rate(self) -> float:
        return self.successes / self.seeds

    @property
    def dart_successes(self) -> int:
        return self.seeds - len(self.dart_failed_seeds)

    def to_json(self) -> dict:
        return {
            "task": self.task,
            "variant": self.variant,
            "seeds": self.seeds,
            "successes": self.successes,
            "success_rate": round(self.success_rate, 4),
            "failed_seeds": self.failed_seeds,
            "dart_noise": self.dart_noise,
            "dart_successes": self.dart_successes if self.dart_noise else None,
            "dart_failed_seeds": self.dart_failed_seeds,
        }


@dataclass(frozen=True)
class CheckReport:
    workspace: Path
    robot: str
    task: str  # the workspace's task (task.yaml)
    arms: list[ArmCheck]
    tasks: dict[str, str]  # every task → "ok" or why it refuses the robot
    task_verdict: str  # the workspace's task: "ok" or why it cannot run (also an unknown name or variant)
    expert: ExpertCheck | None  # None when the workspace's task cannot run
    images: dict[str, Path]  # camera → PNG
    # Links of the robot that touch the table or an object with every arm at home (SimRobot.moved_links_touching).
    touching_at_home: list[str] = field(default_factory=list)
    advice: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """The workspace's task runs and its expert succeeds often enough to collect demonstrations."""
        return self.task_verdict == OK and self.expert is not None and self.expert.success_rate >= EXPERT_TARGET

    def to_json(self) -> dict:
        return {
            "workspace": str(self.workspace),
            "robot": self.robot,
            "ok": self.ok,
            "task": self.task,
            "task_verdict": self.task_verdict,
            "expert": self.expert.to_json() if self.expert else None,
            "arms": [arm.to_json() for arm in self.arms],
            "tasks": self.tasks,
            "images": {name: str(path) for name, path in self.images.items()},
            "touching_at_home": self.touching_at_home,
            "advice": self.advice,
        }

    def summary(self) -> str:
        """The report as a person reads it, one fact per line."""
        lines = [f"{self.workspace} (robot {self.robot!r})"]
        for arm in self.arms:
            gripper = arm.gripper
            lines.append(f"arm {arm.name!r}:")
            lines.append(
                f"  gripper: {gripper.kind}, opens {gripper.opening_mm:.0f} mm (joints {', '.join(gripper.joints)}: "
                f"open {_numbers(gripper.open)}, closed {_numbers(gripper.closed)})"
                if gripper
                else "  gripper: none"
            )
            lines.append(f"  computed region: {_region_text(arm.computed_region)}, top-down reach {arm.reach:.2f} m")
            if arm.region is not None:
                lines.append(f"  region in use ({arm.region_source}): {_region_text(arm.region)}")
                lines.append(f"  IK success over it: {arm.ik_success:.0%} of {arm.ik_tried} top-down goals")
        lines.append("tasks:")
        lines += [f"  {name:<14} {verdict}" for name, verdict in self.tasks.items()]
        if self.expert is not None:
            lines.append(
                f"expert on {self.expert.task} ({self.expert.variant}): {self.expert.successes}/{self.expert.seeds} seeds succeed"
                + (f" (failed: {', '.join(map(str, self.expert.failed_seeds))})" if self.expert.failed_seeds else "")
            )
            if self.expert.dart_noise:
                lines.append(
                    f"  with task.yaml's DART noise ({self.expert.dart_noise:g} m): {self.expert.dart_successes}/{self.expert.seeds} "
                    f"(collect keeps only the successes)"
                )
        else:
            lines.append(f"expert on {self.task}: not run ({self.task_verdict})")
        lines += [f"camera {name}: {path}" for name, path in self.images.items()]
        if self.touching_at_home:
            lines.append(f"touching the table or an object at home: {', '.join(self.touching_at_home)}")
        lines.append(f"verdict: {'ok' if self.ok else 'NOT ready'}")
        lines += [f"advice: {line}" for line in self.advice]
        return "\n".join(lines)


def _region_json(region: Region | None) -> dict | None:
    return None if region is None else {"x": list(region.x), "y": list(region.y)}


def _region_text(region: Region | None) -> str:
    if region is None:
        return "none"
    return f"x {region.x[0]:.3f}..{region.x[1]:.3f}, y {region.y[0]:.3f}..{region.y[1]:.3f} m"


def _numbers(values: list[float]) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"


def _gripper_checks(workspace: Workspace, geometry: RobotGeometry) -> list[GripperCheck | None]:
    spec = workspace.robot
    if any(arm.gripper is not None and arm.gripper.kind is None for arm in spec.arms):
        joint_kinds = {name: joint.kind for name, joint in read_urdf(workspace.urdf_path).joints.items()}
    checks = []
    for index, arm in enumerate(spec.arms):
        gripper = arm.gripper
        if gripper is None:
            checks.append(None)
            continue
        kind = gripper.kind or gripper_kind([joint_kinds[name] for name in gripper.joints])
        checks.append(GripperCheck(kind, list(gripper.joints), list(gripper.open), list(gripper.closed), geometry.opening(index) * 1000))
    return checks


def _arm_checks(workspace: Workspace, geometry: RobotGeometry) -> list[ArmCheck]:
    spec, overridden = workspace.robot, workspace.task.object_region is not None
    arms = []
    for index, (arm, gripper) in enumerate(zip(spec.arms, _gripper_checks(workspace, geometry))):
        computed, region = geometry.top_down(index), geometry.region(index)
        source = None if region is None else ("task.yaml" if index == 0 and overridden else "computed")
        success = top_down_success(spec, geometry.kinematics, index, region) if region is not None else None
        arms.append(
            ArmCheck(
                arm.name,
                gripper,
                computed.region,
                computed.reach,
                region,
                source,
                success.tried if success else 0,
                success.failed if success else (),
            )
        )
    return arms


def _task_verdicts(geometry: RobotGeometry) -> dict[str, str]:
    return {name: get_task(name).refusal(geometry) or OK for name in task_names()}


def _own_task_verdict(workspace: Workspace, verdicts: dict[str, str]) -> str:
    name, variant = workspace.task.task, workspace.task.variant
    if name not in verdicts:
        return f"unknown task {name!r} ({workspace.root / TASK_FILE} task); tasks: {', '.join(verdicts)}"
    if verdicts[name] == OK and variant not in get_task(name).variants:
        return f"task {name!r} has no variant {variant!r} ({workspace.root / TASK_FILE} variant); variants: {', '.join(get_task(name).variants)}"
    return verdicts[name]


def _draw_regions(image: np.ndarray, camera: Camera, pose, regions: list[Region | None]) -> np.ndarray:
    """The image with each region's outline on the table (z = 0), one colour per arm."""
    canvas = Image.fromarray(image)
    draw = ImageDraw.Draw(canvas)
    height, width = image.shape[:2]
    for region, colour in zip(regions, REGION_COLOURS):
        if region is None:
            continue
        corners = np.array(
            [
                [region.x[0], region.y[0], 0.0],
                [region.x[1], region.y[0], 0.0],
                [region.x[1], region.y[1], 0.0],
                [region.x[0], region.y[1], 0.0],
            ]
        )
        # image_positions spans -1..1 across the image, x right and y down.
        pixels = (camera.image_positions(corners, *pose) + 1.0) / 2.0 * np.array([width, height])
        outline = [tuple(point) for point in pixels.tolist()]
        draw.line(outline + outline[:1], fill=colour, width=REGION_LINE_WIDTH)
    return np.asarray(canvas)


def _touching_at_home(scene: Scene, robot: SimRobot) -> list[str]:
    """Robot links touching something after a quarter second at home (contacts need a step)."""
    for _ in range(max(1, round(0.25 * robot.spec.control_rate_hz))):
        scene.step()
    return robot.moved_links_touching()


def _render_views(scene: Scene, robot: SimRobot, workspace: Workspace, regions: list[Region | None], out: Path) -> dict[str, Path]:
    images = {}
    for spec in workspace.robot.cameras:
        camera = Camera(spec)
        pose = WORLD_POSE if spec.frame == "world" else robot.frame_pose(spec.frame)
        path = out / f"check-{spec.name}.png"
        image = _draw_regions(scene.render(camera, *pose), camera, pose, regions)
        write_file_atomic(path, lambda tmp: Image.fromarray(image).save(tmp, format="PNG"))
        images[spec.name] = path
    return images


def _render_without_task(workspace: Workspace, regions: list[Region | None], out: Path) -> tuple[dict[str, Path], list[str]]:
    """The views of the table and the robot at home, for a workspace whose task cannot be built,
    and the links touching the table there."""
    spec = workspace.robot
    scene = Scene(SceneConfig(), spec.control_rate_hz)
    try:
        scene.reset(np.random.default_rng(0))
        robot = SimRobot(scene, spec, workspace.urdf_path)
        robot.reset(np.concatenate([arm.home for arm in spec.arms]), np.ones(len(spec.arms)))
        return _render_views(scene, robot, workspace, regions, out), _touching_at_home(scene, robot)
    finally:
        scene.close()


def _run_expert(env: SimEnv, seeds: int, dart_noise: float, progress: bool) -> ExpertCheck:
    """The expert as it is, and under the DART noise `collect` will apply (the share of attempts it keeps)."""

    def failures(noise: float, label: str) -> list[int]:
        return [
            seed
            for seed in tqdm(range(seeds), desc=label, unit="seed", disable=not progress)
            if not rollout_expert(env, seed, noise).success
        ]

    failed = failures(0.0, f"expert on {env.task.name}")
    dart_failed = failures(dart_noise, "expert with DART noise") if dart_noise else []
    return ExpertCheck(env.task.name, env.variant, seeds, failed, dart_noise, dart_failed)


def _advice(
    workspace: Workspace, arms: list[ArmCheck], verdict: str, verdicts: dict[str, str], expert: ExpertCheck | None, touching: list[str]
) -> list[str]:
    robot_file, task_file = workspace.root / ROBOT_FILE, workspace.root / TASK_FILE
    advice = []
    if touching:
        advice.append(
            f"at home, {', '.join(touching)} touch the table or an object and push on the robot: if they belong to joints no arm "
            f"commands (another arm, a torso), hold those clear with {robot_file} rest_posture (JOINT: VALUE, rad; the others stay at 0); "
            f"else raise {robot_file} base_pose or change the arms' home"
        )
    for index, arm in enumerate(arms):
        if arm.computed_region is None:
            advice.append(
                f"arm {arm.name!r} has no top-down region: point the TCP down at home ({robot_file} arms[{index}].home) "
                f"and check tcp_frame's z is the approach direction (arms[{index}].tcp_frame)"
            )
        if arm.ik_success is not None and arm.ik_success < 1.0:
            x, y, turn = arm.ik_failed[0]
            where = f"e.g. x {x:.3f}, y {y:.3f} m at yaw turn {turn:+.0f} deg"
            if arm.region_source == "task.yaml":
                target = (
                    f"narrow or move {task_file} object_region into the computed one ({_region_text(arm.computed_region)})"
                    if arm.computed_region is not None
                    else f"remove {task_file} object_region and fix the arm first"
                )
            else:
                target = f"set {task_file} object_region to a smaller rectangle inside it"
            advice.append(
                f"the expert's top-down paths miss {len(arm.ik_failed)} of {arm.ik_tried} goals over the region of arm {arm.name!r} "
                f"({where}): {target}"
            )
    task = workspace.task.task
    if verdict != OK:
        runnable = [name for name, reason in verdicts.items() if reason == OK]
        advice.append(
            f"task {task!r} cannot run: {verdict}; "
            + (f"tasks this robot can run: {', '.join(runnable)} ({task_file} task)" if runnable else "no task can run on this robot yet")
        )
    needed = get_task(task).needs.opening if task in verdicts else None
    for index, arm in enumerate(arms):
        if needed is not None and arm.gripper is not None and arm.gripper.opening_mm < needed * 1000:
            advice.append(
                f"the gripper of arm {arm.name!r} opens {arm.gripper.opening_mm:.0f} mm, {task!r} needs {needed * 1000:.0f} mm: "
                f"check {robot_file} arms[{index}].gripper open and closed (closed: jaws touching; open: widest, within the URDF limits) "
                f"and that tcp_frame sits between the fingertips"
            )
    if expert is not None and expert.success_rate < EXPERT_TARGET:
        advice.append(
            f"the scripted expert succeeds on {expert.successes}/{expert.seeds} seeds (needs {EXPERT_TARGET:.0%}): watch a failure with "
            f"`uniact-adapt collect {workspace.root} --episodes 1 --seed {expert.failed_seeds[0]} --keep-failures --video fail.mp4 --out fail`; "
            f"if the objects sit where the IK above misses, narrow {task_file} object_region; if the grasp slips, "
            f"check {robot_file} gripper open/closed and the arms' max_speed"
        )
    if expert is not None and expert.dart_noise and expert.dart_successes < DART_TARGET * expert.seeds:
        advice.append(
            f"under task.yaml's DART noise of {expert.dart_noise:g} m the expert succeeds on {expert.dart_successes}/{expert.seeds} "
            f"seeds: collect will need about {expert.seeds / max(expert.dart_successes, 1):.0f} attempts per demo and keeps "
            f"the calmer ones; lower {task_file} dart_noise (0 collects plain demos)"
        )
    return advice


def check_workspace(workspace: Workspace, *, seeds: int = 10, out: Path, progress: bool = False) -> CheckReport:
    """Measure the workspace's robot against every task and its own task's expert (module docstring);
    writes the camera PNGs to `out`."""
    workspace.require_kinematics("`uniact-adapt check`")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kinematics = workspace.kinematics()
    geometry = robot_geometry(workspace.robot, kinematics, workspace.task)
    arms = _arm_checks(workspace, geometry)
    verdicts = _task_verdicts(geometry)
    verdict = _own_task_verdict(workspace, verdicts)
    regions = [arm.region for arm in arms]
    expert = None
    if verdict == OK:
        env = SimEnv(
            workspace.robot,
            workspace.urdf_path,
            kinematics,
            get_task(workspace.task.task, geometry, workspace.task.variant),
            workspace.task.variant,
            workspace.interface(),
            cameras=[],
        )
        try:
            env.reset(0)
            images = _render_views(env.scene, env.robot, workspace, regions, out)
            touching = _touching_at_home(env.scene, env.robot)
            expert = _run_expert(env, seeds, workspace.task.dart_noise, progress)
        finally:
            env.close()
    else:
        images, touching = _render_without_task(workspace, regions, out)
    return CheckReport(
        workspace=workspace.root,
        robot=workspace.robot.name,
        task=workspace.task.task,
        arms=arms,
        tasks=verdicts,
        task_verdict=verdict,
        expert=expert,
        images=images,
        touching_at_home=touching,
        advice=_advice(workspace, arms, verdict, verdicts, expert, touching),
    )
