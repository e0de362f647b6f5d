"""What `uniact-adapt robots` and `uniact-adapt interfaces` report, as plain data."""

from __future__ import annotations

from pathlib import Path

from uniact_adapt.errors import ConfigError
from uniact_adapt.interfaces import RobotInterface, interface_names, split_interface_name
from uniact_adapt.robot.spec import RawRobotSpec, RobotSpec
from uniact_adapt.templates import load_template, template_names
from uniact_adapt.workspace import ROBOT_FILE, load_robot_spec

CONVENTIONS = """Conventions (all interfaces):
- Poses are in each arm's base frame (robot.yaml: arms[].base_frame), metres and radians.
- The last dimension of each arm is the gripper opening: 0 = closed, 1 = open (absolute in every interface).
- rel_* actions are changes since the previous COMMANDED target (not the measured state).
- Every action becomes a joint command through the safety envelope: at most max_speed / control_rate
  per tick and inside the joint limits of robot.yaml.
- Bimanual interfaces concatenate the arms in robot.yaml order; names are prefixed with the arm name.
"""


def describe_templates() -> list[dict]:
    described = []
    for name in template_names():
        spec, task = load_template(name)
        described.append(
            {
                "name": name,
                "arms": len(spec.arms),
                "dof": sum(arm.dof for arm in spec.arms),
                "cameras": spec.camera_names,
                "interface": spec.interface,
                "task": task.task,
                "urdf": spec.urdf,
            }
        )
    return described


def _robot_spec(robot: str) -> RobotSpec:
    folder = Path(robot)
    if (folder / ROBOT_FILE).is_file():
        spec = load_robot_spec(folder / ROBOT_FILE)
        if isinstance(spec, RawRobotSpec):
            raise ConfigError(
                str(folder / ROBOT_FILE),
                "interface",
                "raw: its action names are its dataset's (meta/info.json), no interface's; `uniact-adapt info HEADS` lists a trained head's",
            )
        return spec
    if robot in template_names():
        return load_template(robot)[0]
    raise ConfigError("--robot", "", f"{robot!r} is neither a template ({', '.join(template_names())}) nor a workspace folder")


# Robots whose dimension names illustrate an interface that does not fit the asked-for robot.
_EXAMPLE_ROBOT_BY_ARMS = {1: "airbot", 2: "airbot_bimanual"}


def describe_interfaces(robot: str = "airbot") -> dict:
    spec = _robot_spec(robot)
    interfaces = []
    for name in interface_names():
        arms = split_interface_name(name)[1]
        shown = spec if arms == len(spec.arms) else load_template(_EXAMPLE_ROBOT_BY_ARMS[arms])[0]
        interface = RobotInterface(name, shown)
        arm = interface.arm_interface
        interfaces.append(
            {
                "name": name,
                "robot": shown.name,
                "summary": arm.summary,
                "frame": arm.frame,
                "rotation": arm.rotation,
                "relative": arm.relative,
                "action_dim": interface.action_dim,
                "action_names": interface.action_names,
            }
        )
    return {"robot": spec.name, "conventions": CONVENTIONS, "interfaces": interfaces}
