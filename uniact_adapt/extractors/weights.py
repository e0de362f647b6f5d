"""Weight files: reading them without running code, loading them strictly, and fingerprinting them.

Shared by the extractors and the head checkpoints: every load goes through `load_strict`, so a
checkpoint that does not fit its module is refused with the offending key names instead of
leaving random weights in place (what `load_state_dict(strict=False)` does silently).
"""

from __future__ import annotations

import hashlib
import math
import pickle
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open
from torch import nn

from uniact_adapt.errors import UniactError

# How many names an error message lists before it only counts the rest.
_NAMES_SHOWN = 5


def read_torch_state_dict(path: Path) -> dict[str, torch.Tensor]:
    """A `torch.save`d flat dict of tensors (the official `.pt` files), unpickled with weights_only=True."""
    path = Path(path)
    if not path.is_file():
        raise UniactError(f"{path}: file not found")
    try:
        # Memory-map the zip format so a 2 GB checkpoint is not read into memory twice.
        state = torch.load(path, map_location="cpu", weights_only=True, mmap=zipfile.is_zipfile(path))
    except pickle.UnpicklingError:
        raise UniactError(f"{path}: holds objects other than tensors; refused, since unpickling them could run code") from None
    except Exception as error:  # torch reports damaged files with many unrelated exception types
        raise UniactError(f"{path}: not a readable PyTorch checkpoint ({first_line(error)})") from None
    if not isinstance(state, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
        raise UniactError(f"{path}: expected a flat dict of name → tensor (a state dict)")
    return state


@dataclass(frozen=True)
class StateDictMismatch:
    """How a state dict differs from the one a module expects (all empty: they fit)."""

    missing: list[str]
    unexpected: list[str]
    wrong_shapes: list[str]  # "name: file [..], model [..]"

    @property
    def ok(self) -> bool:
        return not (self.missing or self.unexpected or self.wrong_shapes)

    def message(self, source: str) -> str:
        parts = [
            _listing(names, what)
            for names, what in [(self.missing, "missing"), (self.unexpected, "unexpected"), (self.wrong_shapes, "wrong shape")]
            if names
        ]
        return f"{source}: weights do not fit the model: " + "; ".join(parts)

    def summary(self) -> dict:
        """For reports: whether the weights fit, and the first few names of each kind of problem."""
        report: dict = {"ok": self.ok}
        for what, names in [("missing", self.missing), ("unexpected", self.unexpected), ("wrong_shapes", self.wrong_shapes)]:
            report[what] = names[:_NAMES_SHOWN]
            report[f"{what}_count"] = len(names)
        return report


def compare_state_dict(expected: Mapping[str, torch.Size], found: Mapping[str, torch.Size]) -> StateDictMismatch:
    """Compare name → shape maps (of a module, of a file)."""
    return StateDictMismatch(
        missing=sorted(expected.keys() - found.keys()),
        unexpected=sorted(found.keys() - expected.keys()),
        wrong_shapes=[
            f"{key}: file {list(found[key])}, model {list(expected[key])}"
            for key in sorted(expected.keys() & found.keys())
            if tuple(found[key]) != tuple(expected[key])
        ],
    )


def shapes_of(state_dict: Mapping[str, torch.Tensor]) -> dict[str, torch.Size]:
    return {key: tensor.shape for key, tensor in state_dict.items()}


def load_strict(module: nn.Module, state_dict: Mapping[str, torch.Tensor], source: str) -> None:
    """Load every tensor of `state_dict` into `module`, or raise a UniactError naming what does not fit."""
    mismatch = compare_state_dict(shapes_of(module.state_dict()), shapes_of(state_dict))
    if not mismatch.ok:
        raise UniactError(mismatch.message(source))
    module.load_state_dict(state_dict, strict=True)


def state_dict_sha256(state_dict: Mapping[str, torch.Tensor], float_dtype: torch.dtype | None = None) -> str:
    """SHA-256 over names, dtypes, shapes and raw bytes of every tensor, in sorted name order.

    `float_dtype` casts floating tensors first, so a model loaded from a bf16 checkpoint hashes
    the same whether it runs in bf16 or fp32 (bf16 → fp32 → bf16 is exact). Hashing raw bytes
    keeps a 2 GB model at a couple of seconds.
    """
    digest = hashlib.sha256()
    for key in sorted(state_dict):
        tensor = state_dict[key].detach()
        if float_dtype is not None and tensor.is_floating_point():
            tensor = tensor.to(float_dtype)
        tensor = tensor.cpu().contiguous()
        digest.update(f"{key}\0{tensor.dtype}\0{list(tensor.shape)}\0".encode())
        digest.update(memoryview(tensor.reshape(-1).view(torch.uint8).numpy()))
    return digest.hexdigest()


def describe_safetensors(path: Path) -> dict:
    """What a safetensors weight file holds (tensor count, values per top-level module, dtypes,
    metadata), read from its header only."""
    path = Path(path)
    values_by_module: dict[str, int] = {}
    dtypes: dict[str, int] = {}
    try:
        with safe_open(path, framework="pt") as handle:
            metadata = handle.metadata() or {}
            names = list(handle.keys())
            for name in names:
                tensor_slice = handle.get_slice(name)
                module = name.split(".", 1)[0]
                values_by_module[module] = values_by_module.get(module, 0) + math.prod(tensor_slice.get_shape())
                dtypes[tensor_slice.get_dtype()] = dtypes.get(tensor_slice.get_dtype(), 0) + 1
    except (SafetensorError, OSError) as error:
        raise UniactError(f"{path}: not a readable safetensors file ({first_line(error)})") from None
    return {
        "kind": "weights",
        "path": str(path),
        "tensors": len(names),
        "values_by_module": values_by_module,
        "dtypes": dtypes,
        "metadata": metadata,
    }


def _listing(names: list[str], what: str) -> str:
    shown = ", ".join(names[:_NAMES_SHOWN])
    more = f" and {len(names) - _NAMES_SHOWN} more" if len(names) > _NAMES_SHOWN else ""
    return f"{len(names)} {what} ({shown}{more})"


def first_line(error: BaseException) -> str:
    """An exception's message cut to one line, for a UniactError that names the file it concerns."""
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
