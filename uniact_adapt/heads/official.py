"""The released UniAct MLP heads (`libero_mlp.pt`, `bridge_mlp.pt`) as this toolkit's MLPHead, and
what `uniact-adapt info` reports for a released `.pt` or a weights `.safetensors` file.

A head file holds `interpreter.<domain>.head.fcN.*` (extractors/official_keys.py); each domain's
MLP loads strictly, sized by its own weights. The official UniAct-0.5B extractor itself is
extractors/uniact_05b.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import torch
from transformers import LlavaOnevisionConfig

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.official_keys import is_head_file, parse_head_key
from uniact_adapt.extractors.uniact_05b import describe_basemodel
from uniact_adapt.extractors.weights import describe_safetensors, load_strict, read_torch_state_dict
from uniact_adapt.heads.config import HeadConfig, MLPHeadConfig
from uniact_adapt.heads.mlp import MLPHead

# The released MLP heads predict the current action and 3 future ones: 28 outputs = 4 × 7.
OFFICIAL_CHUNK_LENGTH = 4


class OfficialHead(NamedTuple):
    domain: str  # e.g. "libero-1-rgb"
    head: MLPHead


def read_official_heads(path: Path) -> list[OfficialHead]:
    """Every MLP head of a released head file (`libero_mlp.pt`, `bridge_mlp.pt`), weights loaded."""
    state = read_torch_state_dict(path)
    by_domain: dict[str, dict[str, torch.Tensor]] = {}
    for key, tensor in state.items():
        parsed = parse_head_key(key)
        if parsed is None:
            raise UniactError(f"{path}: key {key!r} is not an official MLP head key (interpreter.<domain>.head.fcN.*)")
        domain, local_key = parsed
        by_domain.setdefault(domain, {})[local_key] = tensor
    if not by_domain:
        raise UniactError(f"{path}: holds no heads")
    return [OfficialHead(domain, _mlp_head_from(weights, f"{path} ({domain})")) for domain, weights in by_domain.items()]


def load_official_mlp_head(path: Path, domain: str | None = None) -> OfficialHead:
    """One released MLP head; `domain` may be left out when the file holds a single one."""
    heads = {official.domain: official for official in read_official_heads(path)}
    if domain is None and len(heads) == 1:
        return next(iter(heads.values()))
    if domain not in heads:
        raise UniactError(f"{path}: choose a head domain from {', '.join(sorted(heads))}")
    return heads[domain]


def _mlp_head_from(weights: dict[str, torch.Tensor], source: str) -> MLPHead:
    """An MLPHead sized by the weights themselves (hidden sizes, 4-step chunk, action size)."""
    # len(weights) bounds the layer count; a gap in the numbering is left for load_strict to name.
    layer_outputs = [weights[f"layers.{i}.weight"].shape[0] for i in range(len(weights)) if f"layers.{i}.weight" in weights]
    if not layer_outputs or layer_outputs[-1] % OFFICIAL_CHUNK_LENGTH:
        raise UniactError(f"{source}: output size {layer_outputs[-1:] or '?'} is not {OFFICIAL_CHUNK_LENGTH} steps × action size")
    config = HeadConfig(type="mlp", chunk_length=OFFICIAL_CHUNK_LENGTH, mlp=MLPHeadConfig(hidden_sizes=layer_outputs[:-1]))
    head = MLPHead(config, action_dim=layer_outputs[-1] // OFFICIAL_CHUNK_LENGTH)
    load_strict(head, weights, source)
    return head.eval()


def describe_extractor_checkpoint(path: Path, vlm_config: LlavaOnevisionConfig | None = None) -> dict:
    """What `uniact-adapt info` reports for an extractor weight file: a released `.pt` (base model or
    head file) or a safetensors file."""
    path = Path(path)
    if path.suffix == ".safetensors":
        return describe_safetensors(path)
    state = read_torch_state_dict(path)
    if is_head_file(list(state)):
        return _describe_official_heads(path)
    return describe_basemodel(path, state, vlm_config)


def _describe_official_heads(path: Path) -> dict:
    heads = []
    for domain, head in read_official_heads(path):
        heads.append(
            {
                "domain": domain,
                "hidden_sizes": head.config.mlp.hidden_sizes,
                "chunk_length": head.config.chunk_length,
                "action_dim": head.action_dim,
                "parameters": sum(parameter.numel() for parameter in head.parameters()),
            }
        )
    return {"kind": "official UniAct MLP heads", "path": str(path), "heads": heads}
