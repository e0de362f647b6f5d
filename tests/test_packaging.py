"""The package as a user installs it: a wheel carries the templates and the `uniact-adapt` CLI."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_every_python_package_is_listed_in_pyproject():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    library = ROOT / "uniact_adapt"
    found = {".".join(("uniact_adapt",) + init.parent.relative_to(library).parts) for init in library.rglob("__init__.py")}
    assert found - listed == set(), "add these packages to [tool.setuptools] packages in pyproject.toml"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    # Build from a copy: an in-tree build leaves build/, whose stale files would leak into later wheels.
    source = tmp_path_factory.mktemp("source") / "uniact-adapt"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(".venv", "build", "runs", ".git", "*.egg-info", "__pycache__"))
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(source)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    return next(out.glob("uniact_adapt-*.whl"))


def test_wheel_contains_templates_cli_and_no_top_level_cli(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "uniact_adapt_templates/airbot/airbot.urdf" in names
    assert "uniact_adapt_templates/airbot_bimanual/robot.yaml" in names
    assert "uniact_adapt_cli/main.py" in names
    assert not any(n.startswith(("cli/", "robot_templates/", "tests/", "benchmarks/")) for n in names)
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "uniact-adapt = uniact_adapt_cli.main:main" in zipfile.ZipFile(wheel).read(entry_points).decode()


def test_wheel_install_scaffolds_from_its_own_templates(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)], check=True, timeout=300
    )
    code = (
        "import uniact_adapt, uniact_adapt_templates, sys\n"
        "from uniact_adapt.scaffold import new_robot\n"
        "from uniact_adapt.workspace import load_workspace\n"
        "print(uniact_adapt.__file__); print(uniact_adapt_templates.__file__)\n"
        "print(load_workspace(new_robot('airbot', out='ws')).robot.interface)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    module_file, templates_file, interface = result.stdout.split()
    assert module_file.startswith(str(target)) and templates_file.startswith(str(target))
    assert interface == "abs_joint" and (tmp_path / "ws" / "airbot.urdf").is_file()
