"""`uniact-adapt new-robot`: write a validated robot workspace from a template, a URDF, or (interface
`raw`) a LeRobot dataset's cameras, state and action.

Everything is validated before anything is written; the workspace is assembled in a temporary
sibling folder and renamed into place, so a failure leaves no files behind.
"""

from __future__ import annotations

import logging
import math
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from uniact_adapt.config import dump_model, parse_model, umask, write_text_atomic
from uniact_adapt.data.dataset_check import INFO_JSON
from uniact_adapt.data.features import CAMERA_KEY_PREFIX, FeatureMapping
from uniact_adapt.data.reading import CAMERA_DTYPES, feature_of, read_features
from uniact_adapt.errors import ConfigError, UniactError
from uniact_adapt.heads.config import ACTHeadConfig, HeadConfig
from uniact_adapt.interfaces import RAW_INTERFACE, interface_names
from uniact_adapt.robot.collision_parts import split_gripper_collisions
from uniact_adapt.robot.gripper import closed_and_open, gripper_kind
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.render_meshes import MAX_TRIANGLES, RENDER_SUFFIX, simplify_visual_meshes
from uniact_adapt.robot.spec import CameraSpec, Intrinsics, RawRobotSpec, RobotSpec
from uniact_adapt.robot.tcp_convention import (
    CLEARANCE_TOLERANCE,
    FINGERTIP_CLEARANCE,
    FIXED_JAW_TO_TCP,
    ONE_JAW_CLEARANCE,
    convention_rotation,
    fingertip_depth,
    fixed_jaw_face,
    needs_new_frame,
    set_fixed_frame,
)
from uniact_adapt.robot.urdf import UrdfInfo, check_spec_against_urdf, parse_urdf_xml, read_urdf
from uniact_adapt.robot.urdf_import import borrow_missing_efforts, bound_continuous_joints, copy_urdf_with_files
from uniact_adapt.sim.task_config import RegionConfig, TaskConfig
from uniact_adapt.sim.tasks import get_task
from uniact_adapt.sim.tasks.placement import place_arm
from uniact_adapt.sim.tasks.reach import RobotGeometry
from uniact_adapt.templates import load_template, template_dir, template_names
from uniact_adapt.workspace import FEATURES_FILE, HEAD_FILE, ROBOT_FILE, TASK_FILE, check_cameras, make_interface, validate_robot

DEFAULT_TASK = "stack_cube"
# task.yaml's dart_noise for one-arm robots (m at the TCP): `collect`'s default, the level measured
# best for the default head (docs/results.md, DART). Two-arm robots get none: not measured there.
DEFAULT_DART_NOISE = 0.01
# Where a workspace made with --urdf keeps its copy of the URDF and the meshes it references.
URDF_FOLDER = "urdf"
DEFAULT_SPEED = math.pi  # rad/s, for URDF joints that declare no velocity limit
# Cameras of a URDF arm, as the templates place theirs: the primary looks at the object region's
# centre from its far side, up and to the left, as the AIRBOT's does (offset in m along the
# base-to-region direction, to its left, up; computed regions are at most the AIRBOT's size,
# reach.MAX_REGION); the wrist camera sits 12 cm behind the TCP as on every template.
PRIMARY_OFFSET = (0.35, 0.24, 0.38)
PRIMARY_FOV_DEG = 60.0
WRIST_CAMERA = {"name": "wrist", "position": [0.0, 0.05, -0.12], "look_at": [0.0, 0.0, 0.08], "up": [0.0, 1.0, 0.0], "fov_deg": 90.0}
CAMERA_PIXELS = 128
# The sizes `--act-size` writes into head.yaml's `act:` block: UniAct's decoder (ACTHeadConfig's
# defaults, about 21M parameters) for a GPU, and a CPU size that trains within about 25 minutes
# on 2 CPU cores (benchmarks/act_speed.py measures both).
ACT_SIZES = {
    "paper": ACTHeadConfig(),
    "cpu": ACTHeadConfig(d_model=256, n_heads=8, encoder_layers=2, decoder_layers=1, feedforward=1024),
}
ACT_SIZE_NOTES = {
    "paper": "act: UniAct's decoder size (about 21M parameters), for a GPU; `new-robot --act-size cpu` writes one for a CPU.",
    "cpu": "act: a CPU size (about 2.8M parameters, trains on 2 cores); `new-robot --act-size paper` writes UniAct's, for a GPU.",
}


@dataclass(frozen=True)
class UrdfArm:
    """A robot declared from its URDF on the command line."""

    urdf: Path
    tcp_frame: str
    arm_joints: list[str]
    gripper_joints: list[str]
    # Joints no arm commands, held there instead of at 0 (robot.yaml `rest_posture`).
    rest_posture: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class _ToolFrame:
    """Where the TCP of an imported URDF goes: a frame on `parent` (the user's tool link), turned
    by `rotation` to the toolkit's convention."""

    parent: str
    name: str
    rotation: np.ndarray


@dataclass(frozen=True)
class _ImportNotes:
    """What the import changed in the URDF copy, for robot.yaml's header."""

    bounded_joints: list[str]
    light_meshes: list[str]
    # Joints the URDF gives no effort limit, and the effort they were given (the strongest arm joint's).
    borrowed_efforts: tuple[list[str], float | None]


def _imported(arm: UrdfArm, name: str, scratch: Path) -> tuple[UrdfArm, _ToolFrame | None, _ImportNotes]:
    """The arm with its URDF copied (meshes included) into `scratch`, checked on the user's file
    first so errors name it, its named continuous joints bounded to a turn either way, the gripper's
    collision meshes split into convex parts, light copies of heavy visual meshes, and the TCP frame
    turned to the toolkit's convention where it is not."""
    read_urdf(arm.urdf)
    copy = scratch / f"{name}.urdf"
    copy_urdf_with_files(arm.urdf, copy)
    bounded = bound_continuous_joints(copy, arm.arm_joints + arm.gripper_joints)
    notes = _ImportNotes(bounded, simplify_visual_meshes(copy), borrow_missing_efforts(copy, arm.arm_joints))
    split_gripper_collisions(copy, arm.gripper_joints)
    urdf = read_urdf(copy)
    tcp_link = _link_of(copy, arm.tcp_frame)
    joints = urdf.joints
    if tcp_link is None or any(j not in joints for j in arm.arm_joints + arm.gripper_joints):
        return replace(arm, urdf=copy), None, notes  # _spec_from_urdf names what is missing
    gripper = [joints[j] for j in arm.gripper_joints]
    closed, opened = closed_and_open(copy, gripper)
    rotation = convention_rotation(copy, tcp_link, arm.arm_joints, arm.gripper_joints, opened, closed)
    tool = _ToolFrame(tcp_link, f"{tcp_link}_uniact_tcp", rotation)
    if not needs_new_frame(rotation):
        return replace(arm, urdf=copy), tool, notes
    set_fixed_frame(copy, tool.parent, tool.name, rotation)
    return replace(arm, urdf=copy, tcp_frame=tool.name), tool, notes


def _link_of(urdf_path: Path, frame: str) -> str | None:
    """The link a frame name stands for (a link, or a joint's child link), None when unknown."""
    root = parse_urdf_xml(urdf_path)
    if any(link.get("name") == frame for link in root.iter("link")):
        return frame
    for joint in root.iter("joint"):
        child = joint.find("child")
        if joint.get("name") == frame and child is not None:
            return child.get("link")
    return None


def _spec_from_urdf(name: str, arm: UrdfArm, interface: str, tool: _ToolFrame | None = None) -> RobotSpec:
    """The spec of a URDF arm: limits, gripper, a top-down home and base height (`place_arm`), a
    camera; with `tool`, the TCP moved along the approach to sit `FINGERTIP_CLEARANCE` short of
    the fingertips (measured at that home) or, for a single jaw, `ONE_JAW_CLEARANCE` short of them
    and `FIXED_JAW_TO_TCP` from the fixed jaw's face toward it; then the home found again for it."""
    spec = _spec_with_home(name, arm, interface)
    if tool is None:
        return spec
    gripper = spec.arms[0].gripper
    one_jaw = gripper is not None and gripper.kind == "revolute_jaws" and len(gripper.joints) == 1
    clearance = ONE_JAW_CLEARANCE if one_jaw else FINGERTIP_CLEARANCE
    depth = fingertip_depth(arm.urdf, spec)
    along = depth - clearance if depth is not None and abs(depth - clearance) > CLEARANCE_TOLERANCE else 0.0
    face = fixed_jaw_face(arm.urdf, spec) if one_jaw else None
    across = face + FIXED_JAW_TO_TCP if face is not None else 0.0
    if not (along or across):
        return spec
    set_fixed_frame(arm.urdf, tool.parent, tool.name, tool.rotation, tool.rotation @ np.array([across, 0.0, along]))
    return _spec_with_home(name, replace(arm, tcp_frame=tool.name), interface)


def _spec_with_home(name: str, arm: UrdfArm, interface: str) -> RobotSpec:
    source = "--urdf"
    urdf = read_urdf(arm.urdf)
    joints = []
    for flag, names in (("--arm-joints", arm.arm_joints), ("--gripper-joints", arm.gripper_joints)):
        for joint_name in names:
            joint = urdf.joints.get(joint_name)
            if joint is None or joint.kind not in ("revolute", "prismatic"):
                movable = ", ".join(n for n, j in urdf.joints.items() if j.kind in ("revolute", "prismatic", "continuous"))
                raise ConfigError(flag, "", f"no movable joint {joint_name!r} in {arm.urdf.name}; movable joints: {movable}")
            # Two full turns are a real limit; URDFs write ±2π rounded up (xarm6: ±6.28318530718).
            if not (math.isfinite(joint.lower) and math.isfinite(joint.upper)) or joint.upper - joint.lower > 4 * math.pi + 1e-6:
                raise ConfigError(
                    str(arm.urdf), joint_name, f"limits [{joint.lower}, {joint.upper}] are missing or unbounded; add a <limit> to the URDF"
                )
            joints.append(joint)
    if arm.tcp_frame not in urdf.frames:
        raise ConfigError("--tcp-frame", "", f"no link or frame {arm.tcp_frame!r} in {arm.urdf.name}")
    arm_joints, gripper_joints = joints[: len(arm.arm_joints)], joints[len(arm.arm_joints) :]
    lower = [j.lower for j in arm_joints]
    upper = [j.upper for j in arm_joints]
    speed = [j.velocity if 0 < j.velocity < 1e6 else DEFAULT_SPEED for j in arm_joints]
    # The zero posture, clipped into the limits, until a top-down one is found below.
    home = [min(max(0.0, lo), hi) for lo, hi in zip(lower, upper)]
    gripper = None
    if gripper_joints:
        closed, opened = closed_and_open(arm.urdf, gripper_joints)
        try:
            kind = gripper_kind([j.kind for j in gripper_joints])
        except ValueError as error:
            raise ConfigError("--gripper-joints", "", str(error)) from None
        gripper = {"joints": [j.name for j in gripper_joints], "open": opened, "closed": closed, "kind": kind}
    data = {
        "name": name,
        "urdf": str(arm.urdf.resolve()),
        "arms": [
            {
                "name": "arm",
                "base_frame": urdf.root_link,
                "tcp_frame": arm.tcp_frame,
                "joints": [j.name for j in arm_joints],
                "lower": lower,
                "upper": upper,
                "max_speed": speed,
                "home": home,
                "gripper": gripper,
            }
        ],
        "cameras": [],
        "interface": interface,
    }
    if arm.rest_posture:
        data["rest_posture"] = dict(arm.rest_posture)
    # A spec without cameras cannot parse; place the default camera once the arm's reach is known.
    draft = parse_model(RobotSpec, {**data, "cameras": [_camera_looking_at(1.0)]}, source)
    check_spec_against_urdf(draft, urdf, "--rest-posture")  # the rest of the draft comes from the URDF
    placement = place_arm(draft, RobotKinematics(draft, arm.urdf), region_sides=get_task(DEFAULT_TASK).needs.region)
    if placement is not None:  # else the zero posture stays, and the task says why it cannot run yet
        data["arms"][0]["home"] = [round(float(v), 6) for v in placement.home]
        data["base_pose"] = placement.base_pose.model_dump()
    cameras = [_camera_looking_at(_reach_estimate(draft, arm.urdf)), _wrist_camera(arm.tcp_frame)]
    return parse_model(RobotSpec, {**data, "cameras": cameras}, source)


def _task_for_geometry(task: TaskConfig, spec: RobotSpec, urdf_path: Path) -> tuple[TaskConfig, str | None]:
    """The default task with the object region computed from the arm's reach, or, when the arm
    cannot do the task as the URDF sets it up (home, TCP frame), the task as it is and the reason
    in numbers: the workspace is still written, for the user to fix robot.yaml, and `collect` and
    `eval` refuse it with the same reason until then."""
    geometry = RobotGeometry(spec, RobotKinematics(spec, urdf_path))
    reason = get_task(task.task).refusal(geometry)
    if reason is not None:
        return task, reason
    region = geometry.region(0)
    return task.model_copy(update={"object_region": RegionConfig(x=list(region.x), y=list(region.y))}), None


def _reach_estimate(spec: RobotSpec, urdf_path: Path) -> float:
    """Largest base-to-TCP distance over a few random postures (for a default camera placement)."""
    kinematics = RobotKinematics(spec, urdf_path).arms[0]
    rng = np.random.default_rng(0)
    samples = rng.uniform(kinematics.lower, kinematics.upper, size=(200, spec.arms[0].dof))
    return float(max(np.linalg.norm(kinematics.fk(q)[0]) for q in samples)) or 1.0


def cameras_for_region(spec: RobotSpec, region: RegionConfig) -> list[dict]:
    """The primary camera framing the object region and the wrist camera (see PRIMARY_OFFSET)."""
    centre = np.array([sum(region.x) / 2, sum(region.y) / 2])
    forward = centre - np.asarray(spec.base_pose.xyz[:2])
    forward = forward / np.linalg.norm(forward) if np.linalg.norm(forward) > 1e-6 else np.array([1.0, 0.0])
    left = np.array([-forward[1], forward[0]])
    offset = PRIMARY_OFFSET
    look_at = [*centre, 0.02]
    position = [*(centre + offset[0] * forward + offset[1] * left), look_at[2] + offset[2]]
    primary = CameraSpec(
        name="primary",
        position=[round(float(v), 3) for v in position],
        look_at=[round(float(v), 3) for v in look_at],
        width=CAMERA_PIXELS,
        height=CAMERA_PIXELS,
        intrinsics=Intrinsics.from_vertical_fov(PRIMARY_FOV_DEG, CAMERA_PIXELS, CAMERA_PIXELS),
    )
    return [primary.model_dump(), _wrist_camera(spec.arms[0].tcp_frame)]


def _wrist_camera(tcp_frame: str) -> dict:
    mount = {k: v for k, v in WRIST_CAMERA.items() if k != "fov_deg"}
    return CameraSpec(
        **mount,
        frame=tcp_frame,
        width=CAMERA_PIXELS,
        height=CAMERA_PIXELS,
        intrinsics=Intrinsics.from_vertical_fov(WRIST_CAMERA["fov_deg"], CAMERA_PIXELS, CAMERA_PIXELS),
    ).model_dump()


def _camera_looking_at(reach: float) -> dict:
    """A third-person camera in front of and beside the arm, looking at its table workspace (until
    the object region is known)."""
    return CameraSpec(
        name="primary",
        position=[round(1.4 * reach, 3), round(0.6 * reach, 3), round(0.8 * reach, 3)],
        look_at=[round(0.5 * reach, 3), 0.0, 0.05],
        width=CAMERA_PIXELS,
        height=CAMERA_PIXELS,
        intrinsics=Intrinsics.from_vertical_fov(PRIMARY_FOV_DEG, CAMERA_PIXELS, CAMERA_PIXELS),
    ).model_dump()


def _urdf_row(spec: RobotSpec) -> str:
    if not spec.urdf.startswith(f"{URDF_FOLDER}/"):
        return ""
    return f"| `{URDF_FOLDER}/` | the robot's URDF (`{spec.urdf}`) and every mesh it references, copied by `new-robot --urdf`; mesh paths are relative to this folder |\n"


def _workspace_readme(spec: RobotSpec, head: HeadConfig, task: TaskConfig, folder: Path) -> str:
    return f"""# Robot workspace: {spec.name}

Interface `{spec.interface}`, head `{head.type}`, task `{task.task}` ({task.variant}).

| file | what it holds |
|---|---|
| `{ROBOT_FILE}` | robot spec: URDF, arm and gripper joints, limits, home, max speed, control rate, cameras, interface |
| `{HEAD_FILE}` | head config: type, sizes, chunk length, cameras, proprio |
| `{TASK_FILE}` | eval task: task name, variant, episodes, seed |
| `{FEATURES_FILE}` | dataset keys, for a LeRobot dataset recorded elsewhere |
{_urdf_row(spec)}
Every file is validated when a command loads the workspace; edit them freely.

Next steps:

```
uniact-adapt collect {folder} --episodes 200 --workers 2 --out {folder}/demos
uniact-adapt train {folder} --dataset {folder}/demos --out {folder}/heads
uniact-adapt eval {folder} --head {folder}/heads --episodes 50
```

The `train` above does what `{HEAD_FILE}`'s `vision_backbone` says. `trained` (what `new-robot` writes
for the MLP head) trains a copy of the vision backbone with the head on augmented images: 5-7
minutes on a 2-core laptop CPU for 200 demos, and it holds up in cluttered scenes (AIRBOT
`stack_cube`: 86% easy, 72% with clutter). `--frozen-vision-backbone` reads the frozen backbone's
cached features instead: about 2 minutes, 84% easy but 10% with clutter. Numbers from the toolkit's
`benchmarks/results/adaptation.json`.

`uniact-adapt interfaces` explains the action layout of every interface.
"""


def new_robot(
    name: str,
    *,
    interface: str | None = None,
    template: str | None = None,
    urdf: UrdfArm | None = None,
    head: str = "mlp",
    act_size: str = "cpu",
    mlp_recipe: str = "closed_loop",
    out: Path | None = None,
    force: bool = False,
    dataset: Path | None = None,
) -> Path:
    """Validate and write a robot workspace; returns its folder. `dataset`: with interface raw, the
    LeRobot dataset whose cameras, state and action the workspace reads (and only then)."""
    if interface == RAW_INTERFACE and dataset is None:
        raise UniactError("--interface raw takes the robot's cameras, state and action from a LeRobot dataset: give --dataset FOLDER")
    if dataset is not None and interface != RAW_INTERFACE:
        raise UniactError("--dataset goes with --interface raw (the other interfaces take their layout from the URDF)")
    if dataset is not None:
        if template is not None or urdf is not None:
            raise UniactError("--interface raw has no URDF or kinematic model: give --dataset without --template or --urdf")
        return _new_raw_robot(name, Path(dataset), head=head, act_size=act_size, mlp_recipe=mlp_recipe, out=out, force=force)
    # A URDF given with --urdf is imported (copied with its meshes, the TCP convention added)
    # into a scratch folder first: everything is checked on that copy before the workspace gets it.
    with tempfile.TemporaryDirectory(prefix="uniact-urdf-") as scratch:
        return _new_robot(
            name,
            interface=interface,
            template=template,
            urdf=urdf,
            head=head,
            act_size=act_size,
            mlp_recipe=mlp_recipe,
            out=out,
            force=force,
            scratch=Path(scratch),
        )


def _new_robot(
    name: str,
    *,
    interface: str | None,
    template: str | None,
    urdf: UrdfArm | None,
    head: str,
    act_size: str,
    mlp_recipe: str,
    out: Path | None,
    force: bool,
    scratch: Path,
) -> Path:
    if interface is not None and interface not in interface_names():
        raise ConfigError("--interface", "", f"unknown interface {interface!r}; valid: {', '.join(interface_names())}, raw")
    _check_head_options(head, act_size)
    if template and urdf:
        raise UniactError("give either --template or --urdf, not both")
    if template is None and urdf is None:
        if name not in template_names():
            raise UniactError(f"{name!r} is not a template (templates: {', '.join(template_names())}); give --template T or --urdf PATH")
        template = name
    if template is not None and template not in template_names():
        raise ConfigError("--template", "", f"unknown template {template!r}; templates: {', '.join(template_names())}")

    if template is not None:
        spec, task = load_template(template)
        if interface is not None:
            make_interface(spec, interface, "--interface")
        spec = spec.model_copy(update={"name": name, "interface": interface or spec.interface})
        base_dir = template_dir(template)
        local_urdf = "://" not in spec.urdf and not Path(spec.urdf).is_absolute()
        spec = parse_model(RobotSpec, spec.model_dump(), f"new-robot {name}")
    else:
        imported, tool, notes = _imported(urdf, name, scratch)
        spec = _spec_from_urdf(name, imported, interface or "abs_joint", tool)
        task = TaskConfig(task=DEFAULT_TASK)
        base_dir, local_urdf = scratch, False
    if len(spec.arms) == 1 and "dart_noise" not in task.model_fields_set:
        task = task.model_copy(update={"dart_noise": DEFAULT_DART_NOISE})
    source = f"{template_dir(template) / ROBOT_FILE}" if template else "--urdf"
    urdf_info: UrdfInfo = validate_robot(spec, base_dir, source)
    task_problem = None
    if urdf is not None:
        task, task_problem = _task_for_geometry(task, spec, urdf_info.path)
        if task.object_region is not None:
            spec = parse_model(RobotSpec, {**spec.model_dump(), "cameras": cameras_for_region(spec, task.object_region)}, source)

    head_config = _head_config(head, act_size, mlp_recipe, spec.camera_names)
    features = FeatureMapping.default_for(spec.camera_names)
    folder = Path(out) if out is not None else Path(name)
    check_cameras(spec, head_config, features, folder)
    with _staging(folder, force) as staging:
        robot_header = f"Robot spec of {name}. Units: m, rad, rad/s. See README.md."
        if local_urdf:
            shutil.copy2(urdf_info.path, staging / urdf_info.path.name)
            spec = spec.model_copy(update={"urdf": urdf_info.path.name})
        elif urdf is not None:
            workspace_urdf = f"{URDF_FOLDER}/{name}.urdf"
            copy_urdf_with_files(urdf_info.path, staging / workspace_urdf)
            spec = spec.model_copy(update={"urdf": workspace_urdf})
            robot_header += f"\n{workspace_urdf} and its meshes are copied from {urdf.urdf.resolve()}."
            if notes.bounded_joints:
                robot_header += (
                    f"\nContinuous joints {', '.join(notes.bounded_joints)} are revolute in that copy, limited to a turn "
                    f"either way (-2pi..2pi)."
                )
            borrowed, effort = notes.borrowed_efforts
            if borrowed:
                robot_header += (
                    f"\nJoints {', '.join(borrowed)} have no effort limit in the URDF; that copy gives them {effort:g}, "
                    "the strongest arm joint's (the simulator's position control needs one): edit it to the real motors'."
                )
            if notes.light_meshes:
                robot_header += (
                    f"\nVisual meshes of more than {MAX_TRIANGLES} triangles are drawn from light copies "
                    f"(*{RENDER_SUFFIX}, vertices merged on a grid) in that copy, for render speed."
                )
            if spec.arms[0].tcp_frame != urdf.tcp_frame:
                robot_header += (
                    f"\nTCP frame {spec.arms[0].tcp_frame}: {urdf.tcp_frame} turned to the toolkit's convention "
                    f"(z = approach, x = finger opening, {FINGERTIP_CLEARANCE * 100:.0f} cm short of the fingertips), "
                    f"added to that copy."
                )
        write_text_atomic(staging / ROBOT_FILE, dump_model(spec, robot_header))
        write_text_atomic(staging / HEAD_FILE, dump_model(head_config, _head_header(act_size)))
        task_header = "Task run by `uniact-adapt collect` and `uniact-adapt eval`."
        if task_problem is not None:
            task_header += f"\nNot yet runnable: {task.task} {task_problem}.\nEdit robot.yaml (home, tcp_frame) until `uniact-adapt collect` accepts it."
            logging.getLogger(__name__).warning("%s: %s cannot run yet: %s", folder, task.task, task_problem)
        elif urdf is not None:
            task_header += (
                "\nobject_region: where the task puts objects (world x, y, m), computed by new-robot from the arm's\n"
                "top-down reach. Narrow it freely."
            )
        write_text_atomic(staging / TASK_FILE, dump_model(task, task_header))
        write_text_atomic(
            staging / FEATURES_FILE, dump_model(features, "LeRobot dataset keys for each input (defaults: what `collect` writes).")
        )
        write_text_atomic(staging / "README.md", _workspace_readme(spec, head_config, task, folder))
    return folder


def _check_head_options(head: str, act_size: str) -> None:
    if head not in ("mlp", "act"):
        raise ConfigError("--head", "", f"unknown head {head!r}; valid: mlp, act")
    if act_size not in ACT_SIZES:
        raise ConfigError("--act-size", "", f"unknown ACT size {act_size!r}; valid: {', '.join(ACT_SIZES)}")


def _head_config(head: str, act_size: str, mlp_recipe: str, cameras: list[str]) -> HeadConfig:
    """head.yaml for these cameras (the first for the extractor), as --head, --act-size and --mlp-recipe say."""
    try:
        config = HeadConfig.default_for(head, cameras, primary=cameras[0], mlp_recipe=mlp_recipe)
    except ValueError as error:  # an unknown recipe: nothing is written yet
        raise ConfigError("--mlp-recipe", "", str(error)) from None
    return config.model_copy(update={"act": ACT_SIZES[act_size]})


def _head_header(act_size: str) -> str:
    return f"Head config: which head decodes universal actions, and what it sees.\n{ACT_SIZE_NOTES[act_size]}"


@contextmanager
def _staging(folder: Path, force: bool) -> Iterator[Path]:
    """A staging folder beside `folder` for the workspace files, moved into place when the block
    ends, removed when it fails; an existing `folder` is refused unless `force`."""
    if folder.exists() and not force:
        raise UniactError(f"{folder} already exists; pass --force to replace it")
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".tmp"))
    except OSError as error:
        raise _unwritable(folder, error) from None
    staging.chmod(0o777 & ~umask())  # mkdtemp makes it private; a workspace is an ordinary folder
    try:
        yield staging
        _replace_folder(staging, folder)
    except BaseException as error:
        shutil.rmtree(staging, ignore_errors=True)
        if isinstance(error, OSError):
            raise _unwritable(folder, error) from None
        raise


def _camera_size(feature: dict) -> tuple[int, int]:
    """(width, height) of a LeRobot camera feature: by its listed axis names, else (height, width, channels)."""
    shape, names = list(feature["shape"]), feature.get("names")
    if isinstance(names, list) and {"height", "width"} <= set(names) and len(names) == len(shape):
        return shape[names.index("width")], shape[names.index("height")]
    return shape[1], shape[0]


def _new_raw_robot(name: str, dataset: Path, *, head: str, act_size: str, mlp_recipe: str, out: Path | None, force: bool) -> Path:
    """A raw workspace for `dataset`: its cameras (name: the key after `observation.images.`) with their
    sizes in robot.yaml, every camera (the first for the extractor) and, when it has one, its state in
    head.yaml, their keys in features.yaml."""
    _check_head_options(head, act_size)
    features = read_features(dataset)
    defaults = FeatureMapping.default_for([])
    feature_of(features, defaults.action, dataset, "action", "a raw workspace learns the dataset's `action` vector")
    keys = {key.removeprefix(CAMERA_KEY_PREFIX): key for key, feature in features.items() if feature["dtype"] in CAMERA_DTYPES}
    if not keys:
        raise UniactError(f"{dataset / INFO_JSON}: no camera (a video or image feature); the extractor needs one")
    source = f"{dataset / INFO_JSON}"
    cameras = [dict(zip(("name", "width", "height"), (camera, *_camera_size(features[key])))) for camera, key in keys.items()]
    spec = parse_model(RawRobotSpec, {"name": name, "interface": RAW_INTERFACE, "cameras": cameras}, source)
    head_config = _head_config(head, act_size, mlp_recipe, spec.camera_names)
    head_config = head_config.model_copy(update={"use_proprio": head_config.use_proprio and defaults.state in features})
    mapping = FeatureMapping(cameras=keys, state=defaults.state, action=defaults.action)
    folder = Path(out) if out is not None else Path(name)
    with _staging(folder, force) as staging:
        header = f"Robot spec of {name}: interface raw, no URDF or kinematic model.\nCameras and image sizes from {dataset.resolve() / INFO_JSON}."
        write_text_atomic(staging / ROBOT_FILE, dump_model(spec, header))
        write_text_atomic(staging / HEAD_FILE, dump_model(head_config, _head_header(act_size)))
        raw_header = "LeRobot dataset keys for each input; interface raw trains on the state and action as they stand."
        write_text_atomic(staging / FEATURES_FILE, dump_model(mapping, raw_header, only_set=True))
        write_text_atomic(staging / "README.md", _raw_workspace_readme(spec, head_config, folder, dataset))
    return folder


def _raw_workspace_readme(spec: RawRobotSpec, head: HeadConfig, folder: Path, dataset: Path) -> str:
    return f"""# Robot workspace: {spec.name}

Interface `raw` (the dataset's own action vector, no URDF or kinematic model), head `{head.type}`.

| file | what it holds |
|---|---|
| `{ROBOT_FILE}` | name, interface, cameras and their image sizes |
| `{HEAD_FILE}` | head config: type, sizes, chunk length, cameras, proprio |
| `{FEATURES_FILE}` | the dataset keys of each camera, the state and the action |

The head learns the dataset's action and state as they stand, their names from its
`meta/info.json`; the safety envelope refuses a non-finite action and clips each dimension to
the range of the training actions. `collect`, `check` and `eval` need a simulated robot and
refuse this workspace.

Next steps:

```
uniact-adapt train {folder} --dataset {dataset} --out {folder}/heads
uniact-adapt export {folder} --head {folder}/heads --out {folder}/lerobot-policy
```
"""


def _unwritable(folder: Path, error: OSError) -> UniactError:
    """One line for a workspace folder that cannot be created or written (a file in the way, a
    read-only or full disk)."""
    in_the_way = next((parent for parent in folder.parents if parent.exists()), None)
    if in_the_way is not None and not in_the_way.is_dir():
        reason = f"{in_the_way} is a file, not a folder"
    else:
        reason = f"{error.strerror or error}: {error.filename or folder}"
    return UniactError(f"{folder}: cannot write the workspace ({reason}); choose another --out")


def _replace_folder(staging: Path, folder: Path) -> None:
    """Move a finished workspace into place. With --force over an existing workspace, only its
    workspace files are replaced: demos, heads and anything else in it are kept."""
    if not folder.exists():
        staging.rename(folder)
        return
    if not folder.is_dir():
        raise UniactError(f"{folder} exists and is not a folder")
    for item in staging.iterdir():
        target = folder / item.name
        if item.is_dir() and target.is_dir():
            shutil.rmtree(target)  # the urdf/ folder: the old copy of the URDF and its meshes, replaced whole
        item.replace(target)
    staging.rmdir()
