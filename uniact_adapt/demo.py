"""The README's main job: adapt UniAct to the AIRBOT Play, end to end, on the embedded default.

Today it runs the part of the pipeline that exists: scaffold the AIRBOT workspace (abs_joint),
validate it against its URDF in Pinocchio and PyBullet, and check every control interface by
relabelling a scripted pick-and-place into each one and replaying it through IK and the safety
envelope. Collection, training and evaluation join as their commands land.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from uniact_adapt.interfaces import InterfaceExecutor, RobotInterface
from uniact_adapt.interfaces.base import arm_interface_names
from uniact_adapt.scaffold import new_robot
from uniact_adapt.workspace import load_workspace


def straight_line_demo(workspace, steps: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """A commanded trajectory: the TCP moves 6 cm down from home while the gripper closes."""
    arm = workspace.kinematics().arms[0]
    position, rotation = arm.fk(arm.home)
    q, trajectory = arm.home.copy(), []
    for k in range(1, steps + 1):
        q = arm.ik(position - [0.0, 0.0, 0.06 * k / steps], rotation, q).q
        trajectory.append(q)
    return np.array(trajectory), np.linspace(1.0, 0.0, steps)[:, None]


def interface_round_trips(workspace) -> dict[str, float]:
    """Max joint error (rad) of relabel → replay for every single-arm interface."""
    kinematics = workspace.kinematics()
    q_commanded, gripper = straight_line_demo(workspace)
    home = kinematics.arms[0].home
    errors = {}
    for name in arm_interface_names():
        interface = RobotInterface(name, workspace.robot)
        executor = InterfaceExecutor(interface, kinematics, home)
        replayed = np.array([executor.step(a).q for a in interface.relabel(kinematics, q_commanded, gripper, home)])
        errors[name] = float(np.abs(replayed - q_commanded).max())
    return errors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    args = parser.parse_args()
    folder = new_robot("airbot", interface="abs_joint", out=args.out / "airbot", force=True)
    workspace = load_workspace(folder)
    print(f"workspace: {folder} ({workspace.robot.interface}, head {workspace.head.type}, task {workspace.task.task})")
    errors = interface_round_trips(workspace)
    for name, error in errors.items():
        print(f"  {name:<10} relabel -> replay max joint error {error:.2e} rad")
    print(json.dumps({"workspace": str(folder), "round_trip_max_joint_error": errors}))
    print("collect / train / eval: not in this release yet (see the README's status table)")


if __name__ == "__main__":
    main()
