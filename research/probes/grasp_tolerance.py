"""Probe: how far off the cube an arm's grasp may close and still stack it. The `stack_cube` expert
as it is, except that its descent, grasp and lift are shifted by OFFSET along the fingers'
closing axis (x of the TCP's top-down frame), with the cube's edge SIZE; the rest of the expert
places whatever it holds. Measured because adapted heads close 1-2 cm from where the expert closes
(`closest_approach` in eval's results), and the arms whose heads score lowest are the ones whose
grippers leave least room around a 3 cm cube (Baxter's fingers open 42 mm, the AIRBOT's 72 mm).

    python research/probes/grasp_tolerance.py runs/bench-new-arms/airbot/workspace \\
        runs/bench-new-arms/baxter_left_arm/workspace --offsets 0 0.005 0.01 0.015 0.02 --sizes 0.03 0.02 --seeds 10
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from unittest import mock

import uniact_adapt.sim.tasks.stack_cube as stack_cube
from uniact_adapt.collect import rollout_expert
from uniact_adapt.sim.scene import Primitive
from uniact_adapt.sim.waypoints import ArmGoal, Waypoint, follow_waypoints
from uniact_adapt.workspace import load_workspace

GRASP_WAYPOINTS = 4  # above the cube, down, close, lift: the ones the offset moves


def shifted(offset: float):
    """follow_waypoints with the grasp waypoints moved `offset` along each goal's finger axis."""

    def follow(kinematics, start, waypoints, rate_hz):
        moved = []
        for index, waypoint in enumerate(waypoints):
            if index < GRASP_WAYPOINTS:
                goals = tuple(ArmGoal(g.position + offset * g.rotation[:, 0], g.rotation, g.gripper) for g in waypoint.goals)
                waypoint = Waypoint(goals, speed=waypoint.speed, hold=waypoint.hold)
            moved.append(waypoint)
        return follow_waypoints(kinematics, start, moved, rate_hz)

    return follow


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspaces", type=Path, nargs="+")
    parser.add_argument("--offsets", type=float, nargs="+", default=[0.0, 0.005, 0.01, 0.015, 0.02])
    parser.add_argument("--sizes", type=float, nargs="+", default=[0.03])
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    for root in args.workspaces:
        workspace = load_workspace(root)
        env = workspace.sim_env(cameras=[])
        for size in args.sizes:
            cube = Primitive("box", (size,) * 3, stack_cube.CUBE.rgba, mass=stack_cube.CUBE.mass)
            for offset in args.offsets:
                for sign in (1, -1) if offset else (1,):
                    with (
                        mock.patch.object(stack_cube, "CUBE", cube),
                        mock.patch.object(stack_cube, "CUBE_BELOW_TCP", stack_cube.GRASP_HEIGHT - size / 2),
                        mock.patch.object(stack_cube, "follow_waypoints", shifted(sign * offset)),
                    ):
                        successes = sum(rollout_expert(env, seed).success for seed in range(args.seeds))
                    print(
                        json.dumps(
                            {
                                "robot": workspace.robot.name,
                                "cube_m": size,
                                "offset_m": round(sign * offset, 4),
                                "successes": int(successes),
                                "seeds": args.seeds,
                            }
                        ),
                        flush=True,
                    )
        env.close()


if __name__ == "__main__":
    main()
