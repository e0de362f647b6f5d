"""A robot workspace: the folder `uniact-adapt new-robot` writes and every later command reads.

    <workspace>/
      robot.yaml     robot spec (uniact_adapt.robot.spec.RobotSpec)
      head.yaml      head config (uniact_adapt.heads.config.HeadConfig)
      task.yaml      eval task config (uniact_adapt.sim.task_config.TaskConfig)
      features.yaml  dataset feature mapping (uniact_adapt.data.features.FeatureMapping)
      README.md      the next commands
      *.urdf         the robot's URDF when it came from a template

Loading validates every file and the references between them (URDF joints and frames, interface
vs arm count, cameras named by the head and the feature mapping). A workspace builds what its
files configure: `interface()`, `kinematics()` and `sim_env()`.

A raw workspace (`interface: raw`, uniact_adapt.interfaces.raw) has a RawRobotSpec (name,
interface, cameras), no URDF and no task.yaml: its action layout comes from the dataset it trains
on, and the commands that need kinematics or the simulator refuse it (`require_kinematics`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from uniact_adapt.config import load_model, load_yaml, parse_model
from uniact_adapt.data.features import FeatureMapping
from uniact_adapt.errors import ConfigError, UniactError
from uniact_adapt.heads.config import HeadConfig
from uniact_adapt.interfaces import RAW_INTERFACE, RobotInterface, interface_names
from uniact_adapt.robot.gripper import check_gripper_kinds
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import RawRobotSpec, RobotSpec
from uniact_adapt.robot.urdf import UrdfInfo, check_spec_against_urdf, read_urdf, resolve_urdf
from uniact_adapt.sim.env import SimEnv, robot_geometry
from uniact_adapt.sim.scene import SceneConfig
from uniact_adapt.sim.task_config import TaskConfig
from uniact_adapt.sim.tasks import get_task

ROBOT_FILE = "robot.yaml"
HEAD_FILE = "head.yaml"
TASK_FILE = "task.yaml"
FEATURES_FILE = "features.yaml"


@dataclass(frozen=True)
class Workspace:
    root: Path
    robot: RobotSpec | RawRobotSpec
    head: HeadConfig
    task: TaskConfig | None  # None for a raw workspace
    features: FeatureMapping
    urdf_path: Path | None  # None for a raw workspace

    @property
    def raw(self) -> bool:
        return self.robot.interface == RAW_INTERFACE

    def require_kinematics(self, what: str = "the simulator, kinematics and joint commands") -> None:
        """Refuse, in one line, what needs the robot's URDF when the workspace is raw."""
        if self.raw:
            raise UniactError(
                f"{self.root / ROBOT_FILE}: interface raw has no URDF or kinematic model, so {what} is not available; "
                "a raw head runs through `Policy` or `uniact-adapt export` (docs/lerobot.md#raw-actions)"
            )

    def interface(self, name: str | None = None) -> RobotInterface:
        """The workspace's kinematic interface (a raw head's comes from its dataset or checkpoint)."""
        self.require_kinematics()
        return make_interface(self.robot, name or self.robot.interface, str(self.root / ROBOT_FILE))

    def kinematics(self) -> RobotKinematics:
        self.require_kinematics()
        return RobotKinematics(self.robot, self.urdf_path)

    def sim_env(
        self,
        task: str | None = None,
        variant: str | None = None,
        interface: str | None = None,
        cameras: list[str] | None = None,
        scene_config: SceneConfig = SceneConfig(),
    ) -> SimEnv:
        """A simulated environment of this robot: the workspace's task (task.yaml) and interface
        unless named; checks that the task exists, supports the robot and has the variant."""
        self.require_kinematics()
        task_name, variant = task or self.task.task, variant or self.task.variant
        kinematics = self.kinematics()
        return SimEnv(
            self.robot,
            self.urdf_path,
            kinematics,
            get_task(task_name, robot_geometry(self.robot, kinematics, self.task), variant),
            variant,
            self.interface(interface),
            cameras,
            scene_config,
        )


def make_interface(spec: RobotSpec, name: str, source: str) -> RobotInterface:
    """The named interface for this robot, or a ConfigError listing the valid names."""
    try:
        return RobotInterface(name, spec)
    except KeyError:
        raise ConfigError(source, "interface", f"unknown interface {name!r}; valid: {', '.join(interface_names())}") from None
    except ValueError as error:
        raise ConfigError(source, "interface", str(error)) from None


def validate_robot(spec: RobotSpec, base_dir: Path, source: str) -> UrdfInfo:
    """Check a spec against its URDF and its interface; returns what the URDF defines."""
    make_interface(spec, spec.interface, source)
    urdf = read_urdf(resolve_urdf(spec.urdf, base_dir))
    check_spec_against_urdf(spec, urdf, source)
    check_gripper_kinds(spec, {name: joint.kind for name, joint in urdf.joints.items()}, source)
    return urdf


def check_cameras(spec: RobotSpec | RawRobotSpec, head: HeadConfig, features: FeatureMapping, root: Path) -> None:
    known = spec.camera_names
    for field, name in [("extractor_camera", head.extractor_camera)] + [
        (f"backbone_cameras[{i}]", c) for i, c in enumerate(head.backbone_cameras)
    ]:
        if name not in known:
            raise ConfigError(str(root / HEAD_FILE), field, f"camera {name!r} is not in robot.yaml; cameras: {', '.join(known)}")
    for name in features.cameras:
        if name not in known:
            raise ConfigError(
                str(root / FEATURES_FILE), f"cameras.{name}", f"camera {name!r} is not in robot.yaml; cameras: {', '.join(known)}"
            )


def check_raw_features(features: FeatureMapping, root: Path) -> None:
    """A raw head learns the dataset's vectors as they stand: features.yaml converts nothing."""
    default = FeatureMapping.model_fields
    for field in ("state_dimensions", "action_dimensions", "gripper_range"):
        if getattr(features, field) != default[field].default:
            raise ConfigError(
                str(root / FEATURES_FILE),
                field,
                "does not apply with interface raw, which trains on the dataset's state and action as they stand; remove it",
            )


def load_robot_spec(path: Path) -> RobotSpec | RawRobotSpec:
    """A robot.yaml as the spec its interface calls for: RawRobotSpec for `interface: raw`."""
    data = load_yaml(path)
    raw = isinstance(data, dict) and data.get("interface") == RAW_INTERFACE
    return parse_model(RawRobotSpec if raw else RobotSpec, data, str(path))


def load_workspace(root: Path) -> Workspace:
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(str(root), "", "workspace folder not found (create one with `uniact-adapt new-robot`)")
    robot = load_robot_spec(root / ROBOT_FILE)
    raw = robot.interface == RAW_INTERFACE
    urdf_path = None if raw else validate_robot(robot, root, str(root / ROBOT_FILE)).path
    head = load_model(HeadConfig, root / HEAD_FILE)
    task = None if raw else load_model(TaskConfig, root / TASK_FILE)
    features = load_model(FeatureMapping, root / FEATURES_FILE)
    if raw:
        check_raw_features(features, root)
    check_cameras(robot, head, features, root)
    return Workspace(root=root, robot=robot, head=head, task=task, features=features, urdf_path=urdf_path)
