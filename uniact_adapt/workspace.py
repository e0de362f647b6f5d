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
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from uniact_adapt.config import load_model
from uniact_adapt.data.features import FeatureMapping
from uniact_adapt.errors import ConfigError
from uniact_adapt.heads.config import HeadConfig
from uniact_adapt.interfaces import RobotInterface, interface_names
from uniact_adapt.robot.gripper import check_gripper_kinds
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import RobotSpec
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
    robot: RobotSpec
    head: HeadConfig
    task: TaskConfig
    features: FeatureMapping
    urdf_path: Path

    def interface(self, name: str | None = None) -> RobotInterface:
        return make_interface(self.robot, name or self.robot.interface, str(self.root / ROBOT_FILE))

    def kinematics(self) -> RobotKinematics:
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


def check_cameras(spec: RobotSpec, head: HeadConfig, features: FeatureMapping, root: Path) -> None:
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


def load_workspace(root: Path) -> Workspace:
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(str(root), "", "workspace folder not found (create one with `uniact-adapt new-robot`)")
    robot = load_model(RobotSpec, root / ROBOT_FILE)
    urdf = validate_robot(robot, root, str(root / ROBOT_FILE))
    head = load_model(HeadConfig, root / HEAD_FILE)
    task = load_model(TaskConfig, root / TASK_FILE)
    features = load_model(FeatureMapping, root / FEATURES_FILE)
    check_cameras(robot, head, features, root)
    return Workspace(root=root, robot=robot, head=head, task=task, features=features, urdf_path=urdf.path)
