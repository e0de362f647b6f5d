"""Imports point one way: down the library's layers, never up.

LAYERS is the order, lowest first; a module belongs to the layer of the longest name listed that
is it or a package above it. A module may import its own layer and the layers below; an import
of a higher layer fails the test, naming both modules and both layers. Imports inside functions
and under `if TYPE_CHECKING:` count as well: they are dependencies all the same.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "uniact_adapt"

LAYERS: list[tuple[str, tuple[str, ...]]] = [
    # Errors, YAML configs, name registries, file locks and worker pools: the building blocks of every layer.
    (
        "foundation",
        ("uniact_adapt.errors", "uniact_adapt.config", "uniact_adapt.registry", "uniact_adapt.locking", "uniact_adapt.processes"),
    ),
    ("robot", ("uniact_adapt.robot",)),  # robot spec, URDF, kinematics, grippers
    ("interfaces", ("uniact_adapt.interfaces",)),  # control interfaces and the safety envelope
    ("sim", ("uniact_adapt.sim",)),  # PyBullet scene, tasks and their experts, the sim env
    ("data", ("uniact_adapt.data",)),  # LeRobot datasets: recording sim episodes, checks, normalization
    ("extractors", ("uniact_adapt.extractors",)),  # u*: codebook, vision backbone, extractors, LoRA
    ("heads", ("uniact_adapt.heads",)),  # heads, their checkpoints, the released UniAct heads
    # The robot folder and the templates it starts from: binds the configs of every layer below.
    ("workspace", ("uniact_adapt.workspace", "uniact_adapt.templates")),
    # Deployment: the policy and its evaluation need no training code.
    ("policy", ("uniact_adapt.policy",)),
    ("evaluation", ("uniact_adapt.evaluation",)),
    ("training", ("uniact_adapt.training",)),
    ("pretraining", ("uniact_adapt.pretraining",)),
    # Whole commands over a workspace, and the package's own `uniact_adapt.Policy`.
    (
        "commands",
        (
            "uniact_adapt.collect",
            "uniact_adapt.replay",
            "uniact_adapt.check",
            "uniact_adapt.describe",
            "uniact_adapt.scaffold",
            "uniact_adapt.demo",
            "uniact_adapt.universal_actions",
            "uniact_adapt.play",
            "uniact_adapt.play_interactive",
            "uniact_adapt",
        ),
    ),
    ("cli", ("uniact_adapt_cli",)),  # ./cli, the Typer app: nothing in the library imports it
]
RANK = {layer: rank for rank, (layer, _) in enumerate(LAYERS)}
OWNER = {name: layer for layer, names in LAYERS for name in names}


def layer_of(module: str) -> str | None:
    """The layer of a module name; None for a name in no layer (third-party, or a module LAYERS
    misses). The package root `uniact_adapt` places its own __init__ only, not the modules in it."""
    if module == "uniact_adapt":
        return OWNER[module]
    parts = module.split(".")
    for end in range(len(parts), 1 if parts[0] == "uniact_adapt" else 0, -1):
        layer = OWNER.get(".".join(parts[:end]))
        if layer is not None:
            return layer
    return None


def module_name(path: Path, package: Path) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, module: str, known: set[str]) -> list[tuple[str, int]]:
    """(imported module, line) for every import statement of a file, at any depth; `from X import
    name` counts as X.name when that is one of the `known` modules, else as X."""
    is_package = path.name == "__init__.py"
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package, one package up per further dot
                parts = module.split(".")
                base = parts[: len(parts) - (0 if is_package else 1) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for alias in node.names:
                submodule = f"{target}.{alias.name}"
                found.append((submodule if submodule in known else target, node.lineno))
    return list(dict.fromkeys(found))  # one per module a statement imports


def upward_imports(package: Path = PACKAGE) -> tuple[list[str], list[str]]:
    """(modules that belong to no layer, imports that point up the layers), as messages."""
    paths = sorted(package.rglob("*.py"))
    known = {module_name(path, package) for path in paths}
    unplaced, upward = [], []
    for path in paths:
        module = module_name(path, package)
        layer = layer_of(module)
        where = path.relative_to(package.parent)
        if layer is None:
            unplaced.append(f"{module} ({where})")
            continue
        for target, line in imported_modules(path, module, known):
            target_layer = layer_of(target)
            if target_layer is not None and RANK[target_layer] > RANK[layer]:
                upward.append(f"{module} (layer {layer}) imports {target} (layer {target_layer}), which is above it: {where}:{line}")
    return unplaced, upward


def test_imports_point_down_the_layers():
    unplaced, upward = upward_imports()
    assert not unplaced, "modules in no layer of tests/test_layers.py LAYERS (add them where they belong):\n" + "\n".join(unplaced)
    assert not upward, "imports that point up the layers (order: " + " → ".join(RANK) + "):\n" + "\n".join(upward)


def test_every_name_in_the_layers_exists():
    """A stale entry (a module moved or removed) would silently stop placing anything."""
    modules = {module_name(path, PACKAGE) for path in PACKAGE.rglob("*.py")}
    packages = {name.rsplit(".", 1)[0] for name in modules if "." in name}
    missing = [name for name in OWNER if name != "uniact_adapt_cli" and name not in modules | packages]
    assert not missing, f"LAYERS names modules that do not exist: {', '.join(missing)}"
    assert (PACKAGE.parent / "cli" / "main.py").is_file()  # uniact_adapt_cli is ./cli


def test_an_upward_import_is_caught(tmp_path):
    """The scan itself, on a small package: upward imports at the top, relative, and inside a
    function are reported; a module in no layer too."""
    package = tmp_path / "uniact_adapt"
    files = {
        "__init__.py": "",
        "errors.py": "",
        "config.py": "from uniact_adapt.errors import UniactError\n",
        "workspace.py": "from uniact_adapt.robot import spec\n",
        "robot/__init__.py": "",
        "robot/spec.py": (
            "import numpy\n"
            "from uniact_adapt.config import StrictModel\n"
            "from .. import workspace\n"
            "def load():\n"
            "    from uniact_adapt.training.trainer import train_head\n"
        ),
        "training/__init__.py": "",
        "training/trainer.py": "from uniact_adapt import Policy\n",
        "stray.py": "",
    }
    for name, text in files.items():
        (package / name).parent.mkdir(parents=True, exist_ok=True)
        (package / name).write_text(text)
    unplaced, upward = upward_imports(package)
    assert unplaced == ["uniact_adapt.stray (uniact_adapt/stray.py)"]
    assert upward == [
        "uniact_adapt.robot.spec (layer robot) imports uniact_adapt.workspace (layer workspace), which is above it: uniact_adapt/robot/spec.py:3",
        "uniact_adapt.robot.spec (layer robot) imports uniact_adapt.training.trainer (layer training), which is above it: "
        "uniact_adapt/robot/spec.py:5",
        "uniact_adapt.training.trainer (layer training) imports uniact_adapt (layer commands), which is above it: "
        "uniact_adapt/training/trainer.py:1",
    ]
