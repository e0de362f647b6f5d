"""Control interfaces: action layouts and exact conversions to and from joint commands."""

from uniact_adapt.interfaces.raw import RAW_INTERFACE, ActionBounds, RawInterface
from uniact_adapt.interfaces.robot_interface import (
    InterfaceExecutor,
    JointCommand,
    RobotInterface,
    interface_names,
    split_interface_name,
)
from uniact_adapt.interfaces.safety import SafetyEnvelope

__all__ = [
    "RAW_INTERFACE",
    "ActionBounds",
    "InterfaceExecutor",
    "JointCommand",
    "RawInterface",
    "RobotInterface",
    "SafetyEnvelope",
    "interface_names",
    "split_interface_name",
]
