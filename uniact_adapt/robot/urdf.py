"""Finding a spec's URDF and checking the spec against it, in both Pinocchio and PyBullet.

Both simulators must accept the file: Pinocchio computes kinematics (interfaces, IK) and PyBullet
simulates it, and a spec that names a joint or frame one of them lacks would fail much later.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin

from uniact_adapt.errors import ConfigError
from uniact_adapt.robot.spec import RobotSpec

# URDFs shipped by Python packages, referenced as `<scheme>://<path inside the package data>`.
_PACKAGE_SCHEMES = ("pybullet_data", "example-robot-data")


def _package_file(scheme: str, subpath: str) -> Path:
    if scheme == "pybullet_data":
        import pybullet_data

        return Path(pybullet_data.getDataPath()) / subpath
    import example_robot_data

    # getModelPath returns the installed `robots` folder that holds `subpath`.
    try:
        return Path(example_robot_data.getModelPath(subpath)) / subpath
    except OSError:
        raise ConfigError("robot.yaml", "urdf", f"example-robot-data has no {subpath!r}") from None


def resolve_urdf(reference: str, base_dir: Path) -> Path:
    """The file a spec's `urdf` field points to (relative paths are relative to `base_dir`)."""
    scheme, sep, rest = reference.partition("://")
    if sep and scheme in _PACKAGE_SCHEMES:
        path = _package_file(scheme, rest)
    elif sep:
        raise ConfigError("robot.yaml", "urdf", f"unknown scheme {scheme!r}; allowed: {', '.join(_PACKAGE_SCHEMES)} or a file path")
    else:
        path = Path(reference).expanduser()
        path = path if path.is_absolute() else Path(base_dir) / path
    return path.resolve()


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str  # "revolute", "prismatic", "continuous", "fixed" or another Pinocchio joint kind
    lower: float
    upper: float
    velocity: float


@dataclass(frozen=True)
class UrdfInfo:
    """What a URDF defines, read with Pinocchio and cross-checked with PyBullet."""

    path: Path
    root_link: str
    joints: dict[str, UrdfJoint]
    frames: frozenset[str]  # links and joints


@contextlib.contextmanager
def quiet_c_output():
    """PyBullet's C code prints banners and warnings to fd 1 and 2; keep CLI output clean."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
        os.dup2(devnull.fileno(), 2)
    try:
        yield
    finally:
        libc.fflush(None)  # drop what C stdio buffered while the fds pointed to /dev/null
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)


def _pybullet_joint_names(path: Path) -> list[str]:
    with quiet_c_output():
        import pybullet as p  # prints its build time on first import

        client = p.connect(p.DIRECT)
        try:
            body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
            return [p.getJointInfo(body, i, physicsClientId=client)[1].decode() for i in range(p.getNumJoints(body, physicsClientId=client))]
        except p.error as error:
            raise ConfigError(str(path), "", f"PyBullet cannot load this URDF ({error})") from None
        finally:
            p.disconnect(client)


def _pinocchio_kind(joint_model: pin.JointModel) -> str:
    short = joint_model.shortname()
    if short.startswith("JointModelR") and "U" in short:
        return "continuous"
    if short.startswith("JointModelR"):
        return "revolute"
    if short.startswith("JointModelP"):
        return "prismatic"
    return short


def read_urdf(path: Path) -> UrdfInfo:
    """Parse a URDF with Pinocchio and PyBullet; a file either cannot load is refused."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(str(path), "", "URDF file not found")
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as error:
        raise ConfigError(str(path), "", f"Pinocchio cannot parse this URDF ({str(error).splitlines()[0]})") from None
    joints = {}
    for joint_id in range(1, model.njoints):
        joint_model = model.joints[joint_id]
        start = joint_model.idx_q
        lower = model.lowerPositionLimit[start] if joint_model.nq == 1 else float("-inf")
        upper = model.upperPositionLimit[start] if joint_model.nq == 1 else float("inf")
        velocity = model.velocityLimit[joint_model.idx_v] if joint_model.nv == 1 else float("inf")
        name = model.names[joint_id]
        joints[name] = UrdfJoint(name, _pinocchio_kind(joint_model), float(lower), float(upper), float(velocity))
    frames = frozenset(frame.name for frame in model.frames)
    pybullet_joints = set(_pybullet_joint_names(path))
    missing = [name for name in joints if name not in pybullet_joints]
    if missing:
        raise ConfigError(str(path), "", f"PyBullet does not see joints {missing} that Pinocchio parses")
    # Pinocchio folds fixed joints into frames; keep them so errors can say "fixed".
    for frame in model.frames:
        if frame.type == pin.FrameType.FIXED_JOINT:
            joints.setdefault(frame.name, UrdfJoint(frame.name, "fixed", 0.0, 0.0, 0.0))
    root = model.frames[1].name if len(model.frames) > 1 else "universe"
    return UrdfInfo(path=path, root_link=root, joints=joints, frames=frames)


def check_spec_against_urdf(spec: RobotSpec, urdf: UrdfInfo, source: str = "robot.yaml") -> None:
    """Every joint and frame the spec names exists, moves, and has limits inside the URDF's."""
    movable = sorted(name for name, joint in urdf.joints.items() if joint.kind in ("revolute", "prismatic"))

    def joint_error(field: str, name: str) -> ConfigError:
        if name in urdf.joints:
            return ConfigError(source, field, f"joint {name!r} is {urdf.joints[name].kind}; only revolute and prismatic joints can be commanded")
        return ConfigError(source, field, f"no joint {name!r} in {urdf.path.name}; movable joints: {', '.join(movable)}")

    tolerance = 1e-6
    for a, arm in enumerate(spec.arms):
        where = f"arms[{a}]"
        for field in ("base_frame", "tcp_frame"):
            frame = getattr(arm, field)
            if frame not in urdf.frames:
                raise ConfigError(source, f"{where}.{field}", f"no link or frame {frame!r} in {urdf.path.name}")
        for j, name in enumerate(arm.joints):
            joint = urdf.joints.get(name)
            if joint is None or joint.kind not in ("revolute", "prismatic"):
                raise joint_error(f"{where}.joints[{j}]", name)
            if arm.lower[j] < joint.lower - tolerance or arm.upper[j] > joint.upper + tolerance:
                raise ConfigError(
                    source, f"{where}.lower/upper[{j}]",
                    f"limits [{arm.lower[j]}, {arm.upper[j]}] of {name} exceed the URDF's [{joint.lower}, {joint.upper}]",
                )
        if arm.gripper:
            for j, name in enumerate(arm.gripper.joints):
                joint = urdf.joints.get(name)
                if joint is None or joint.kind not in ("revolute", "prismatic"):
                    raise joint_error(f"{where}.gripper.joints[{j}]", name)
                for field in ("open", "closed"):
                    value = getattr(arm.gripper, field)[j]
                    if not joint.lower - tolerance <= value <= joint.upper + tolerance:
                        raise ConfigError(source, f"{where}.gripper.{field}[{j}]", f"{value} is outside {name}'s limits [{joint.lower}, {joint.upper}]")
    for c, camera in enumerate(spec.cameras):
        if camera.frame != "world" and camera.frame not in urdf.frames:
            raise ConfigError(source, f"cameras[{c}].frame", f"no link or frame {camera.frame!r} in {urdf.path.name} (or use 'world')")
