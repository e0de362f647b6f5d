"""Typed, validated configuration files (YAML) shared by every config of the toolkit.

Every config is a pydantic model that forbids unknown fields, so a typo in a hand-edited file is
an error that names the file and the field instead of a silently ignored key.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import pydantic
import yaml

from uniact_adapt.errors import ConfigError


class StrictModel(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, validate_default=True)


M = TypeVar("M", bound=StrictModel)


def _field_path(loc: tuple) -> str:
    path = ""
    for part in loc:
        if isinstance(part, int):
            path += f"[{part}]"
        else:
            path += f".{part}" if path else str(part)
    return path


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def validation_error(source: str, error: pydantic.ValidationError) -> ConfigError:
    """The first problem of a pydantic error as a one-line ConfigError."""
    first = error.errors(include_url=False)[0]
    message = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        message = "unknown field"
    elif first["type"] != "missing" and "input" in first and not isinstance(first["input"], dict):  # a whole section: its message says it
        message = f"{_short(first['input'])} is not allowed: {message}"
    return ConfigError(source, _field_path(first["loc"]), message)


def parse_model(cls: type[M], data: object, source: str, context: dict | None = None) -> M:
    try:
        return cls.model_validate(data, context=context)
    except pydantic.ValidationError as error:
        raise validation_error(source, error) from None


def load_yaml(path: Path) -> object:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(str(path), "", "file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else ""
        raise ConfigError(str(path), where, f"not valid YAML ({getattr(error, 'problem', error)})") from None
    if data is None:  # no content, or only comments
        raise ConfigError(str(path), "", "the file is empty (it holds no settings)")
    return data


def load_model(cls: type[M], path: Path, context: dict | None = None) -> M:
    """Load and validate a YAML config file; errors name the file and the field."""
    return parse_model(cls, load_yaml(path), str(path), context)


class _ReadableDumper(yaml.SafeDumper):
    """Block-style mappings, but lists of plain numbers/strings on one line (joint vectors)."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flat = all(isinstance(item, (int, float, str, bool)) or item is None for item in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)


_ReadableDumper.add_representer(list, _represent_list)


def dump_model(model: StrictModel, header: str = "", only_set: bool = False) -> str:
    """YAML text of a config, in field order, with an optional comment header; `only_set`: only
    the fields the model was given (the others keep their defaults when it is loaded)."""
    body = yaml.dump(model.model_dump(mode="json", exclude_unset=only_set), Dumper=_ReadableDumper, sort_keys=False, width=100)
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return comment + body


def umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish(tmp: str, path: Path) -> None:
    """Give a finished temporary file ordinary permissions (mkstemp makes it private) and move it in place."""
    os.chmod(tmp, 0o666 & ~umask())
    os.replace(tmp, path)


def write_text_atomic(path: Path, text: str) -> None:
    """Write a file so that readers see either the old or the complete new content."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
        _publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_file_atomic(path: Path, write: Callable[[str], None]) -> None:
    """Like write_text_atomic, for a file that `write(temporary_path)` produces (an image, tensors)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        _publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_safetensors_atomic(tensors: dict, path: Path) -> None:
    """Like write_text_atomic, for a safetensors file of named tensors."""
    from safetensors.torch import save_file

    write_file_atomic(path, lambda tmp: save_file(tensors, tmp))
