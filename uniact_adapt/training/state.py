"""Resumable training state: model, optimizer, step and RNG, as safetensors + JSON.

`state-<step>.safetensors` holds every tensor (model weights, optimizer moments, RNG states);
`state.json` names the newest complete tensor file and holds the rest. Each file is written
atomically and the JSON last, so a kill at any moment leaves the previous complete state.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file

from uniact_adapt.config import write_safetensors_atomic, write_text_atomic
from uniact_adapt.errors import UniactError

STATE_JSON = "state.json"


def _flatten_optimizer(state: dict) -> tuple[dict[str, torch.Tensor], dict]:
    tensors, scalars = {}, {}
    for param_id, values in state["state"].items():
        for name, value in values.items():
            if isinstance(value, torch.Tensor):
                tensors[f"optimizer.{param_id}.{name}"] = value.detach().cpu().contiguous()
            else:
                scalars[f"{param_id}.{name}"] = value
    return tensors, {"param_groups": state["param_groups"], "scalars": scalars}


def _unflatten_optimizer(tensors: dict[str, torch.Tensor], meta: dict) -> dict:
    state: dict[int, dict] = {}
    for key, value in tensors.items():
        if key.startswith("optimizer."):
            _, param_id, name = key.split(".", 2)
            state.setdefault(int(param_id), {})[name] = value
    for key, value in meta["scalars"].items():
        param_id, name = key.split(".", 1)
        state.setdefault(int(param_id), {})[name] = value
    return {"state": state, "param_groups": meta["param_groups"]}


def save_state(
    folder: Path, step: int, model: torch.nn.Module, optimizer: torch.optim.Optimizer, generator: torch.Generator, extra: dict
) -> None:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    optimizer_tensors, optimizer_meta = _flatten_optimizer(optimizer.state_dict())
    tensors = {f"model.{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    tensors |= optimizer_tensors
    tensors["rng.batches"] = generator.get_state()
    tensors["rng.torch"] = torch.get_rng_state()
    name = f"state-{step:08d}.safetensors"
    write_safetensors_atomic(tensors, folder / name)
    previous = load_state_meta(folder)
    write_text_atomic(folder / STATE_JSON, json.dumps({"step": step, "tensors": name, "optimizer": optimizer_meta, **extra}) + "\n")
    if previous and previous["tensors"] != name:
        (folder / previous["tensors"]).unlink(missing_ok=True)


def load_state_meta(folder: Path) -> dict | None:
    path = Path(folder) / STATE_JSON
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        raise UniactError(f"{path}: training state is damaged (not valid JSON); delete the folder to start over") from None


def restore_state(folder: Path, model: torch.nn.Module, optimizer: torch.optim.Optimizer, generator: torch.Generator) -> dict:
    """Load the newest state into model, optimizer and generator; returns the JSON part."""
    meta = load_state_meta(folder)
    if meta is None:
        raise UniactError(f"{folder}: no training state to resume (run without --resume first)")
    path = Path(folder) / meta["tensors"]
    try:
        tensors = load_file(path)
    except (SafetensorError, OSError) as error:
        raise UniactError(f"{path}: training state is damaged ({error}); delete the folder to start over") from None
    model_state = {k.removeprefix("model."): v for k, v in tensors.items() if k.startswith("model.")}
    model.load_state_dict(model_state, strict=True)
    optimizer.load_state_dict(_unflatten_optimizer(tensors, meta["optimizer"]))
    generator.set_state(tensors["rng.batches"])
    torch.set_rng_state(tensors["rng.torch"])
    return meta
