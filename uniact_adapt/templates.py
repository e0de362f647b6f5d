"""Robot templates shipped in the package (`robot_templates/<name>/robot.yaml` + `task.yaml`)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from uniact_adapt.config import load_model
from uniact_adapt.robot.spec import RobotSpec
from uniact_adapt.sim.task_config import TaskConfig


def templates_root() -> Path:
    # A real folder both in an editable install and in a wheel (package data is unzipped).
    return Path(str(resources.files("uniact_adapt_templates")))


def template_names() -> list[str]:
    return sorted(p.name for p in templates_root().iterdir() if (p / "robot.yaml").is_file())


def template_dir(name: str) -> Path:
    return templates_root() / name


def load_template(name: str) -> tuple[RobotSpec, TaskConfig]:
    folder = template_dir(name)
    return load_model(RobotSpec, folder / "robot.yaml"), load_model(TaskConfig, folder / "task.yaml")
