"""What the adaptation benchmarks share: the default extractor and workspaces scaffolded once."""

from __future__ import annotations

from pathlib import Path


def default_extractor_name(requested: str | None) -> str:
    """The requested extractor, else the shipped uniact-mini, else its untrained stand-in."""
    from uniact_adapt.extractors.registry import EMBEDDED_WEIGHTS

    return requested or ("uniact-mini" if EMBEDDED_WEIGHTS.is_file() else "uniact-mini-random")


def workspace_at(folder: Path, robot: str, **new_robot_options):
    """The workspace in `folder`, written by `new-robot` on the first run and reused by reruns."""
    from uniact_adapt.scaffold import new_robot
    from uniact_adapt.workspace import ROBOT_FILE, load_workspace

    if not (folder / ROBOT_FILE).is_file():
        new_robot(robot, out=folder, **new_robot_options)
    return load_workspace(folder)


def workspace_for_task(folder: Path, robot: str, *, task: str, variant: str, episodes: int, **new_robot_options):
    """workspace_at, with task.yaml set to run `task` / `variant` for `episodes` evaluation episodes."""
    from uniact_adapt.config import dump_model, write_text_atomic
    from uniact_adapt.workspace import TASK_FILE, load_workspace

    scaffolded = workspace_at(folder, robot, **new_robot_options)
    task_config = scaffolded.task.model_copy(update={"task": task, "variant": variant, "episodes": episodes})
    write_text_atomic(folder / TASK_FILE, dump_model(task_config, "Task run by `uniact-adapt collect` and `uniact-adapt eval`."))
    return load_workspace(folder)


def reuse_or_run(path: Path, settings: dict, run, folder: Path | None = None):
    """run()'s result, saved in `path` with the settings it was made with; reused by a rerun with the same settings.

    `folder`: what run() writes (e.g. a head it trains, resuming what it finds there). Where `path`
    records other settings (weights shipped since, another budget) the folder is emptied first, so
    the run starts afresh instead of resuming, or refusing to resume, the other run's state."""
    import json
    import shutil

    from uniact_adapt.config import write_text_atomic

    if path.is_file():
        saved = json.loads(path.read_text())
        if saved["settings"] == settings:
            return saved["result"]
        if folder is not None and folder.exists():
            shutil.rmtree(folder)
    result = run()
    write_text_atomic(path, json.dumps({"settings": settings, "result": result}, indent=2) + "\n")
    return result


def repo_relative(value, root: Path):
    """`value` (JSON-like) with every path under `root` written relative to it, so that committed
    results read the same on every machine."""
    if isinstance(value, str):
        return value.replace(f"{root}/", "")
    if isinstance(value, dict):
        return {key: repo_relative(item, root) for key, item in value.items()}
    if isinstance(value, list):
        return [repo_relative(item, root) for item in value]
    return value


# How near (m) the TCP must come to a cube's centre to count as having reached it: inside the
# 3 cm cube's footprint radius plus a little.
REACHED = 0.03


def instruction_result(report: dict) -> dict:
    """A language-test evaluation's row: an `eval` summary scored as following the instruction, and
    which cube its episodes went for (instruction_scores)."""
    return {
        "follows_instruction": report["success_rate"],
        "ci95": report["ci95"],
        "episodes": report["episodes"],
        **instruction_scores(report["results_file"]),
        "results_file": report["results_file"],
    }


def instruction_scores(results_file: Path) -> dict:
    """Which cube an evaluation's episodes went for, from the closest approaches `eval` records.

    `lift` lists the named cube first among its objects; a head that goes for it reaches it
    before it reaches the other one, whether or not the grasp and lift then work."""
    import json

    import numpy as np

    from uniact_adapt.evaluation import wilson_interval

    approaches = [e["closest_approach"] for e in json.loads(Path(results_file).read_text())["per_episode"]]
    reached = sum(a[0] <= REACHED and a[0] < min(a[1:]) for a in approaches)
    nearer = sum(a[0] < min(a[1:]) for a in approaches)
    return {
        "reached_named_cube": reached / len(approaches),
        "reached_named_cube_ci95": list(wilson_interval(reached, len(approaches))),
        "reached_means": f"the TCP came within {REACHED * 100:.0f} cm of the named cube's centre and nearer than to the other cube",
        # Which cube the head went for, however far it got, and how far it got.
        "named_cube_nearer": nearer / len(approaches),
        "median_closest_approach_m": {
            "named_cube": float(np.median([a[0] for a in approaches])),
            "other_cube": float(np.median([min(a[1:]) for a in approaches])),
        },
    }
