"""Where the TCP of a one-jaw gripper should sit: the SO-101's scripted expert on stack_cube
against the TCP's distance from the fixed jaw's inner face (`FIXED_JAW_TO_TCP`) and its
clearance short of the fingertips (`ONE_JAW_CLEARANCE`), each setting through `new-robot --urdf`
and `check` (robot/tcp_convention.py; docs/your-own-robot.md quotes the result):

    python -m benchmarks.one_jaw_offset --json          # writes benchmarks/results/one_jaw_offset.json; 20 seeds per setting
    python -m benchmarks.one_jaw_offset --settings 0.013,0.019 --seeds 2
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path
from unittest import mock

ROOT = Path(__file__).resolve().parents[1]
# (from the fixed jaw's face, short of the fingertips), m: the shipped setting first.
DEFAULT_SETTINGS = ["0.013,0.019", "0.011,0.019", "0.014,0.019", "0.024,0.019", "0.013,0.016", "0.013,0.022", "0.013,0.010"]


def expert_success(face: float, clearance: float, seeds: int, folder: Path) -> dict:
    import uniact_adapt.scaffold as scaffolding
    from benchmarks.new_arms import scaffold_in_process
    from uniact_adapt.check import check_workspace
    from uniact_adapt.workspace import load_workspace

    with mock.patch.object(scaffolding, "FIXED_JAW_TO_TCP", face), mock.patch.object(scaffolding, "ONE_JAW_CLEARANCE", clearance):
        workspace = scaffold_in_process("so101", folder)
    report = check_workspace(load_workspace(workspace), seeds=seeds, out=folder / "check")
    expert = report.expert
    return {
        "from_fixed_jaw_face_m": face,
        "short_of_tips_m": clearance,
        "seeds": seeds,
        "successes": None if expert is None else expert.successes,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--settings", nargs="+", default=DEFAULT_SETTINGS, help="FACE,CLEARANCE pairs in metres")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "one_jaw_offset.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for index, setting in enumerate(args.settings):
            face, clearance = (float(v) for v in setting.split(","))
            rows.append(expert_success(face, clearance, args.seeds, Path(scratch) / f"so101-{index}"))
            print(json.dumps(rows[-1]) if args.json else rows[-1], flush=True)
    from uniact_adapt.config import write_text_atomic

    command = f"python -m benchmarks.one_jaw_offset --settings {' '.join(args.settings)} --seeds {args.seeds}"
    write_text_atomic(args.results, json.dumps({"command": command, "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
