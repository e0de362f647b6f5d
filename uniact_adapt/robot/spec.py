"""The robot spec (`robot.yaml`): everything the toolkit needs to know about one robot.

A spec is immutable once loaded (the Pinocchio idea: a frozen model, per-use state elsewhere).
Parsing checks types and internal consistency; `uniact_adapt.robot.urdf_check` checks the spec
against its URDF (joints, frames, limits) before anything is written or simulated.

Conventions (also in docs/interfaces.md):
- Lengths in metres, angles in radians, speeds in rad/s (m/s for prismatic joints).
- The gripper command is an *opening* in [0, 1]: 0 = closed, 1 = open, mapped linearly onto each
  finger joint between its `closed` and `open` position (here, and nowhere else).
- Camera poses are given by `position`, `look_at` and `up`, all in `frame` (`world` or a URDF
  link/frame name, e.g. the TCP for a wrist camera).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import pydantic

from uniact_adapt.config import StrictModel

Vec3 = Annotated[list[float], pydantic.Field(min_length=3, max_length=3)]
Name = Annotated[str, pydantic.Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")]
GripperKind = Literal["prismatic_fingers", "revolute_jaws"]


def _finite(values: list[float], what: str) -> list[float]:
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{what} must be finite numbers")
    return values


class Pose(StrictModel):
    """A rigid transform: translation, then roll-pitch-yaw (URDF convention R = Rz·Ry·Rx)."""

    xyz: Vec3 = [0.0, 0.0, 0.0]
    rpy: Vec3 = [0.0, 0.0, 0.0]


class GripperSpec(StrictModel):
    joints: list[Name] = pydantic.Field(min_length=1)
    open: list[float]
    closed: list[float]
    # `prismatic_fingers` or `revolute_jaws` (uniact_adapt.robot.gripper); checked against the
    # URDF's joint types. Left out, the joint types alone say it.
    kind: GripperKind | None = None

    @pydantic.model_validator(mode="after")
    def _one_position_per_joint(self) -> GripperSpec:
        for field in ("open", "closed"):
            values = getattr(self, field)
            if len(values) != len(self.joints):
                raise ValueError(f"{field} has {len(values)} values for {len(self.joints)} gripper joints")
            _finite(values, field)
        if self.open == self.closed:
            raise ValueError("open and closed positions are equal: the gripper could not move")
        return self

    def joint_positions(self, opening: float) -> list[float]:
        """Finger joint positions for an opening in [0, 1] (clipped): the single gripper mapping."""
        opening = min(max(float(opening), 0.0), 1.0)
        return [c + opening * (o - c) for o, c in zip(self.open, self.closed)]

    def opening(self, positions: list[float]) -> float:
        """Inverse of `joint_positions`: the mean opening of the fingers, clipped to [0, 1]."""
        ratios = [(q - c) / (o - c) for q, o, c in zip(positions, self.open, self.closed) if o != c]
        return min(max(sum(ratios) / len(ratios), 0.0), 1.0)


class ArmSpec(StrictModel):
    """One arm: its joint chain from `base_frame` to `tcp_frame`, limits, home and gripper."""

    name: Name = "arm"
    # Frame in which end-effector interfaces express poses (the arm's own base).
    base_frame: Name
    # Tool centre point; for the AIRBOT template z is the approach direction, x the finger axis.
    tcp_frame: Name
    joints: list[Name] = pydantic.Field(min_length=1)
    lower: list[float]
    upper: list[float]
    # Speed cap per joint; the safety envelope allows max_speed / control_rate_hz per control tick.
    max_speed: list[float]
    home: list[float]
    gripper: GripperSpec | None = None

    @pydantic.model_validator(mode="after")
    def _vectors_match_joints(self) -> ArmSpec:
        n = len(self.joints)
        if len(set(self.joints)) != n:
            raise ValueError("a joint is listed twice")
        for field in ("lower", "upper", "max_speed", "home"):
            values = getattr(self, field)
            if len(values) != n:
                raise ValueError(f"{field} has {len(values)} values for {n} joints")
            _finite(values, field)
        for joint, lo, hi, speed, home in zip(self.joints, self.lower, self.upper, self.max_speed, self.home):
            if not lo < hi:
                raise ValueError(f"joint {joint}: lower limit {lo} is not below upper limit {hi}")
            if speed <= 0:
                raise ValueError(f"joint {joint}: max_speed {speed} must be positive")
            if not lo <= home <= hi:
                raise ValueError(f"joint {joint}: home {home} is outside the limits [{lo}, {hi}]")
        if self.gripper and set(self.gripper.joints) & set(self.joints):
            raise ValueError("a gripper joint is also listed as an arm joint")
        return self

    @property
    def dof(self) -> int:
        return len(self.joints)


class Intrinsics(StrictModel):
    """Pinhole intrinsics in pixels."""

    fx: pydantic.PositiveFloat
    fy: pydantic.PositiveFloat
    cx: float
    cy: float

    @classmethod
    def from_vertical_fov(cls, fov_deg: float, width: int, height: int) -> Intrinsics:
        focal = (height / 2) / math.tan(math.radians(fov_deg) / 2)
        return cls(fx=focal, fy=focal, cx=width / 2, cy=height / 2)


class CameraSpec(StrictModel):
    name: Name
    frame: Name = "world"
    position: Vec3
    look_at: Vec3
    up: Vec3 = [0.0, 0.0, 1.0]
    width: int = pydantic.Field(gt=0, le=4096)
    height: int = pydantic.Field(gt=0, le=4096)
    intrinsics: Intrinsics
    near: pydantic.PositiveFloat = 0.01
    far: pydantic.PositiveFloat = 5.0

    @pydantic.model_validator(mode="after")
    def _view_is_defined(self) -> CameraSpec:
        view = [t - p for t, p in zip(self.look_at, self.position)]
        norm = math.sqrt(sum(v * v for v in view))
        if norm < 1e-9:
            raise ValueError("look_at equals position: the view direction is undefined")
        up_norm = math.sqrt(sum(u * u for u in self.up))
        cos = abs(sum(v * u for v, u in zip(view, self.up))) / (norm * up_norm) if up_norm else 1.0
        if cos > 0.999:
            raise ValueError("up is zero or parallel to the view direction")
        if not self.near < self.far:
            raise ValueError(f"near {self.near} must be below far {self.far}")
        return self


class _Cameras:
    """Looking a robot's cameras up by name (robot specs of either kind)."""

    cameras: list

    def camera(self, name: str):
        for camera in self.cameras:
            if camera.name == name:
                return camera
        raise KeyError(name)

    @property
    def camera_names(self) -> list[str]:
        return [c.name for c in self.cameras]


class RobotSpec(_Cameras, StrictModel):
    name: Name
    # A path relative to the workspace folder, an absolute path, or `pybullet_data://...` /
    # `example-robot-data://...` for URDFs shipped by those packages.
    urdf: str
    # Where the URDF root sits in the simulated world.
    base_pose: Pose = Pose()
    control_rate_hz: float = pydantic.Field(20.0, gt=0, le=1000)
    arms: list[ArmSpec] = pydantic.Field(min_length=1, max_length=2)
    cameras: list[CameraSpec] = pydantic.Field(min_length=1)
    # The control interface actions are expressed in (see `uniact-adapt interfaces`).
    interface: Name
    # Where joints that no arm or gripper commands are held (rad, or m for a sliding joint), in the
    # simulator and in the kinematic model alike: the rest of a whole-robot URDF (the other arm, a
    # torso, a head). A joint left out is held at 0.
    rest_posture: dict[Name, float] = {}

    @pydantic.model_validator(mode="after")
    def _names_unique(self) -> RobotSpec:
        for what, names in (("arm", [a.name for a in self.arms]), ("camera", [c.name for c in self.cameras])):
            if len(set(names)) != len(names):
                raise ValueError(f"two {what}s share a name: {names}")
        joints = [j for arm in self.arms for j in arm.joints + (arm.gripper.joints if arm.gripper else [])]
        if len(set(joints)) != len(joints):
            raise ValueError("a joint belongs to two arms or grippers")
        _finite(list(self.rest_posture.values()), "rest_posture")
        commanded = sorted(set(self.rest_posture) & set(joints))
        if commanded:
            raise ValueError(f"rest_posture holds {commanded[0]!r}, which an arm or gripper commands; list only the other joints")
        return self


# The interface of a robot we have no kinematic model of (uniact_adapt.interfaces.raw).
RAW_INTERFACE = "raw"


class RawCamera(StrictModel):
    """A camera of a raw robot: its name and the image size the dataset records."""

    name: Name
    width: int = pydantic.Field(gt=0, le=4096)
    height: int = pydantic.Field(gt=0, le=4096)


class RawRobotSpec(_Cameras, StrictModel):
    """`robot.yaml` of a robot whose actions have no kinematic conversion here (`interface: raw`):
    no URDF, arms or limits; a head learns the dataset's action vector as it stands."""

    name: Name
    interface: Literal["raw"]
    cameras: list[RawCamera] = pydantic.Field(min_length=1)

    @pydantic.model_validator(mode="before")
    @classmethod
    def _no_kinematics(cls, data: object) -> object:
        if isinstance(data, dict):
            kinematic = [field for field in RobotSpec.model_fields if field in data and field not in cls.model_fields]
            if kinematic:
                raise ValueError(
                    f"interface raw has no kinematic model, so {', '.join(kinematic)} do not apply; a raw robot.yaml holds "
                    f"name, interface and cameras (or choose a kinematic interface: `uniact-adapt interfaces`)"
                )
        return data

    @pydantic.model_validator(mode="after")
    def _cameras_unique(self) -> RawRobotSpec:
        if len(set(self.camera_names)) != len(self.cameras):
            raise ValueError(f"two cameras share a name: {self.camera_names}")
        return self
