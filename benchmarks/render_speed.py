"""Time per rendered image of an arm's cameras with the light visual meshes `new-robot --urdf`
writes (robot/render_meshes.py) and with the URDF's own meshes, at the first observation of
episode seed 0 (the arms of benchmarks/new_arms.py, each scaffolded twice, in-process):

    python -m benchmarks.render_speed --arms so101 baxter_left_arm airbot --json    # writes benchmarks/results/render_speed.json

A template arm (airbot) has no light copies; its two rows are the same workspace.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from unittest import mock

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 20


def milliseconds_per_image(workspace_folder: Path) -> dict[str, float]:
    from uniact_adapt.sim.env import WORLD_POSE
    from uniact_adapt.workspace import load_workspace

    env = load_workspace(workspace_folder).sim_env()
    try:
        env.reset(0)
        timings = {}
        for camera in env._cameras:
            pose = WORLD_POSE if camera.spec.frame == "world" else env.robot.frame_pose(camera.spec.frame)
            start = time.perf_counter()
            for _ in range(REPEATS):
                env.scene.render(camera, *pose)
            timings[camera.spec.name] = round((time.perf_counter() - start) / REPEATS * 1000, 1)
        return timings
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", nargs="+", default=["so101", "baxter_left_arm", "airbot"])
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "render_speed.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    import torch

    import uniact_adapt.robot.render_meshes as render_meshes
    from benchmarks.new_arms import scaffold_in_process

    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for arm in args.arms:
            light = milliseconds_per_image(scaffold_in_process(arm, Path(scratch) / f"{arm}-light"))
            with mock.patch.object(render_meshes, "MAX_TRIANGLES", 10**12):  # nothing is heavy: the URDF's own meshes
                own = milliseconds_per_image(scaffold_in_process(arm, Path(scratch) / f"{arm}-own"))
            rows.append({"arm": arm, "light_meshes_ms": light, "own_meshes_ms": own})
    from uniact_adapt.config import write_text_atomic

    results = {"command": "python -m benchmarks.render_speed --arms " + " ".join(args.arms), "repeats": REPEATS, "rows": rows}
    write_text_atomic(args.results, json.dumps(results, indent=2) + "\n")
    if args.json:
        print(json.dumps(results))
    else:
        for row in rows:
            print(row)


if __name__ == "__main__":
    main()
