"""The paper's §4.5 claims about universal actions, on the embedded uniact-mini.

    python -m benchmarks.universal_actions --json      # writes benchmarks/results/universal_actions.json
    python -m benchmarks.universal_actions --episodes 2 --codes 3 100 --steps-per-code 2 \\
        --work /tmp/ua-quick --results /tmp/ua-quick.json                      # a quick check

1. Code utilization: for each (robot, task) of `--js-robots` × `--tasks` (template robots the
   model was pretrained on, scenes from seed 900000 on, which pretraining never drew), the
   histogram of the codes the frozen extractor picks on `--episodes` expert episodes (`uniact-adapt
   collect` then `uniact-adapt codes`), and the Jensen-Shannon divergence (nats) between every two
   (robot, task) pairs: the paper finds one task's codes closer across robots (0.34) than two
   tasks' on one robot (0.44-0.60). Reported: the mean over same-task/different-robot pairs and
   over different-task/same-robot pairs.
2. Consistency: `uniact-adapt explore` over `--robots` with their pretraining heads: each code
   held `--steps-per-code` steps from the same start, consistent when every two robots' TCP
   displacements point within `--angle` degrees; the paper inspected the 256 codes by eye and
   found at least 40% consistent.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HELD_OUT_SEED = 900_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-universal-actions")
    parser.add_argument("--js-robots", nargs="+", default=["panda", "z1"])
    parser.add_argument("--tasks", nargs="+", default=["lift", "pick_place"])
    parser.add_argument("--episodes", type=int, default=10, help="expert episodes per (robot, task)")
    parser.add_argument("--robots", nargs="+", default=["panda", "z1", "xarm6"], help="robots of the consistency test")
    parser.add_argument("--codes", nargs="+", type=int, default=None, help="codes of the consistency test (default: all 256)")
    parser.add_argument("--steps-per-code", type=int, default=10)
    parser.add_argument("--angle", type=float, default=45.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "universal_actions.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    import numpy as np

    from benchmarks.benchmark_setup import repo_relative, workspace_for_task
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.extractors.codebook import NUM_CODES
    from uniact_adapt.extractors.registry import EMBEDDED_HEADS, load_extractor
    from uniact_adapt.play import explore_codes, robot_policies
    from uniact_adapt.universal_actions import dataset_code_groups, js_divergence

    extractor = load_extractor("uniact-mini")
    commands, pairs, datasets = [], [], []
    for robot in args.js_robots:
        for task in args.tasks:
            folder = args.work / f"{robot}_{task}"
            workspace = workspace_for_task(folder / "workspace", robot, task=task, variant="easy", episodes=args.episodes)
            demos = folder / "demos"
            config = CollectConfig(
                episodes=args.episodes, seed=HELD_OUT_SEED, workers=args.workers, cameras=[workspace.head.extractor_camera], dart_noise=0.0
            )
            collect(workspace, demos, config, resume=demos.exists(), progress=not args.json)
            commands.append(
                f"uniact-adapt collect {workspace.root} --episodes {args.episodes} --seed {HELD_OUT_SEED} --dart-noise 0 "
                f"--cameras {workspace.head.extractor_camera} --workers {args.workers} --out {demos}"
            )
            datasets.append(str(demos))
            counts = np.sum([group.counts for group in dataset_code_groups(extractor, demos)], axis=0)
            pairs.append(
                {
                    "robot": robot,
                    "task": task,
                    "counts": counts.tolist(),
                    "frames": int(counts.sum()),
                    "codes_used": int((counts > 0).sum()),
                }
            )
    commands.append(f"uniact-adapt codes {' '.join(datasets)}")
    matrix = [[round(js_divergence(a["counts"], b["counts"]), 4) for b in pairs] for a in pairs]
    same_task = [matrix[i][j] for i, a in enumerate(pairs) for j, b in enumerate(pairs) if i < j and a["task"] == b["task"]]
    same_robot = [matrix[i][j] for i, a in enumerate(pairs) for j, b in enumerate(pairs) if i < j and a["robot"] == b["robot"]]

    policies = robot_policies(args.robots, EMBEDDED_HEADS, args.work / "explore" / "workspaces")
    codes = args.codes or list(range(NUM_CODES))
    explored = explore_codes(policies, codes, steps_per_code=args.steps_per_code, angle_deg=args.angle, out=args.work / "explore")
    codes_arg = "all" if args.codes is None else ",".join(map(str, codes))
    commands.append(
        f"uniact-adapt explore --robots {','.join(args.robots)} --codes {codes_arg} --steps-per-code {args.steps_per_code} "
        f"--angle {args.angle:g} --out {args.work / 'explore'}"
    )
    result = repo_relative(
        {
            "extractor": "uniact-mini",
            "utilization": {
                "pairs": [{k: v for k, v in p.items() if k != "counts"} for p in pairs],
                "js_divergence": matrix,
                "js_units": "nats, within [0, ln 2]",
                "same_task_different_robot": {"mean": round(float(np.mean(same_task)), 4), "values": same_task},
                "different_task_same_robot": {"mean": round(float(np.mean(same_robot)), 4), "values": same_robot},
                "paper": {"same_task_different_robot": 0.34, "otherwise": [0.44, 0.60]},
                "episodes_per_pair": args.episodes,
                "seeds": f"{HELD_OUT_SEED}..",
            },
            "consistency": {
                "robots": explored.robots,
                "codes": len(codes),
                "steps_per_code": args.steps_per_code,
                "angle_deg": args.angle,
                "consistent_codes": sum(explored.consistent.values()),
                "consistent_fraction": round(explored.consistent_fraction, 4),
                "paper": "at least 40% of the 256 codes, by inspection",
                "seed": explored.seed,
                "contact_sheet": explored.contact_sheet,
            },
            "command": " ".join(["python -m benchmarks.universal_actions", *sys.argv[1:]]),
            "commands": commands,
        },
        ROOT,
    )
    write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
