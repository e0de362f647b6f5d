"""Can any variant of the privileged MLP imitate the AIRBOT stack_cube expert from 20 demos?

The screens of research/log.md (2026-12-24, late: issue 40's 20-demo target). The head of
`benchmarks/privileged_bc.py` (true cube and cuboid poses plus proprio in, 16-step chunks out,
training seed 0, 50 episodes from seed 100000) with one recipe change at a time:

    python research/probes/privileged_low_data.py 20 base
    python research/probes/privileged_low_data.py 20 delta=1            # joint targets relative to the measured joints
    python research/probes/privileged_low_data.py 20 delta=1,shift=0    # ... relative to the noise-free joints
    python research/probes/privileged_low_data.py 20 steps=1500         # or noise=0.1, wd=0.1, hidden=128
    python research/probes/privileged_low_data.py 20 objnoise=0.01      # Gaussian noise (m) on the objects' positions
    python research/probes/privileged_low_data.py 20 base --workspace runs/low-data/airbot_abs_eef \\
        --dataset runs/low-data/demos_20_abs_eef                        # abs_eef targets (relabelled demos)

DEMOS N takes the first N episodes of the transfer benchmark's runs/bench-transfer/demos_100
(seeds 0..N-1, the episodes of its demos_N) or of --dataset. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

import benchmarks.privileged_bc as privileged

DEFAULTS = {"noise": 0.05, "steps": 6000, "delta": False, "wd": 1e-4, "hidden": 512, "shift": True, "objnoise": 0.0}
OBJECT_POSITIONS = (0, 7)  # where the cube's and the cuboid's xyz start in `privileged.object_state`
ARM_JOINTS = 6  # the AIRBOT's: the first 6 action and proprio dimensions


def recipe(variant: str) -> dict:
    options = dict(DEFAULTS)
    for item in variant.split(","):
        if item == "base":
            continue
        key, value = item.split("=")
        options[key] = value == "1" if isinstance(DEFAULTS[key], bool) else type(DEFAULTS[key])(float(value))
    return options


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("demos", type=int, help="the first N episodes of the dataset")
    parser.add_argument("variant", help="base, or comma-separated key=value of " + ", ".join(DEFAULTS))
    parser.add_argument("--workspace", type=Path, default=Path("runs/bench-transfer/airbot"))
    parser.add_argument("--dataset", type=Path, default=Path("runs/bench-transfer/demos_100"))
    args = parser.parse_args()

    from benchmarks.benchmark_setup import workspace_at
    from uniact_adapt.data.recording import open_dataset, read_info
    from uniact_adapt.robot.urdf import quiet_c_output

    torch.set_num_threads(1)
    options = recipe(args.variant)
    workspace = workspace_at(args.workspace, "airbot", interface="abs_joint")
    root = args.dataset
    info = read_info(root)
    if len(info.episodes) < args.demos:
        raise SystemExit(f"{root} holds {len(info.episodes)} episodes, fewer than {args.demos}")
    info = info.model_copy(update={"episodes": info.episodes[: args.demos]})  # replayed_inputs stops there
    with quiet_c_output():
        dataset = open_dataset(root)
    env = workspace.sim_env(info.task, info.variant, cameras=[])
    inputs, chunks, _ = privileged.replayed_inputs(env, workspace, root, dataset, info)
    predict = privileged.train_mlp(
        inputs,
        chunks,
        dataset.meta.features["observation.state"]["shape"][0],
        options["noise"],
        steps=int(options["steps"]),
        hidden=int(options["hidden"]),
        weight_decay=options["wd"],
        input_noise={start + axis: options["objnoise"] for start in OBJECT_POSITIONS for axis in range(3)},
        relative_joints=ARM_JOINTS if options["delta"] else 0,
        relative_to_noisy=options["shift"],
    )
    solved = privileged.closed_loop_success(env, predict, privileged.privileged_inputs, 50, workspace.task.max_steps)
    env.close()
    print(json.dumps({"demos": args.demos, "dataset": str(root), "variant": args.variant, "recipe": options, "success": solved / 50}))


if __name__ == "__main__":
    main()
