"""Choosing an extractor by name, as `--extractor NAME [--checkpoint P --processor P]` does.

- `uniact-mini` (default): the embedded pretrained model shipped in this package; its weights
  are verified against the SHA-256 recorded in its JSON before use. With `--checkpoint RUN`, the
  extractor of a finished `uniact-adapt pretrain` run instead (its folder, or its
  `extractor.safetensors` with `card.json` beside it), without shipping it.
- `uniact-0.5b`: the official UniAct-0.5B from a local `basemodel.pt` (`--checkpoint`) and the
  LLaVA-OneVision processor files (`--processor`), both downloaded by the user.
- `uniact-mini-random`: uniact-mini's architecture with seeded random weights: a stand-in for
  development and tests, and the "from scratch" baseline; never a pretrained model.
"""

from __future__ import annotations

import hashlib
import json
from abc import ABC, abstractmethod
from pathlib import Path
from typing import ClassVar

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.base import Extractor
from uniact_adapt.extractors.mini import MiniConfig, MiniExtractor
from uniact_adapt.extractors.weights import first_line, load_strict
from uniact_adapt.registry import Registry

DEFAULT_EXTRACTOR = "uniact-mini"
EMBEDDED_DIR = Path(__file__).parent / "embedded"
EMBEDDED_WEIGHTS = EMBEDDED_DIR / "uniact-mini.safetensors"
EMBEDDED_CARD = EMBEDDED_DIR / "uniact-mini.json"
# What `uniact-adapt pretrain` leaves in its `out` folder (pretraining/card.py writes them), and
# its heads folder: one head per pretraining domain, shipped beside the weights.
RUN_WEIGHTS, RUN_CARD, RUN_HEADS = "extractor.safetensors", "card.json", "heads"
EMBEDDED_HEADS = EMBEDDED_DIR / RUN_HEADS


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class RandomMiniExtractor(MiniExtractor):
    name = "uniact-mini-random"


def random_mini(seed: int = 0, config: MiniConfig | None = None) -> MiniExtractor:
    torch.manual_seed(seed)
    return RandomMiniExtractor(config).eval()


def load_embedded(weights: Path = EMBEDDED_WEIGHTS, card: Path = EMBEDDED_CARD) -> MiniExtractor:
    """The shipped uniact-mini, refusing weights whose hash differs from the card's."""
    if not (weights.is_file() and card.is_file()):
        raise UniactError(
            f"the embedded uniact-mini weights are not in this install ({weights}); "
            "use --extractor uniact-0.5b --checkpoint PATH, or uniact-mini-random for an untrained stand-in"
        )
    meta = json.loads(card.read_text())
    if file_sha256(weights) != meta["weights_file_sha256"]:
        raise UniactError(f"{weights}: SHA-256 differs from {card.name}; the embedded weights are damaged, reinstall uniact-adapt")
    model = MiniExtractor(MiniConfig(**meta["config"]))
    load_strict(model, load_file(weights), str(weights))
    return model.eval()


def load_pretraining_run(path: Path) -> MiniExtractor:
    """The extractor of a finished pretraining run: its folder or its weights file, the run's card beside them."""
    path = Path(path)
    weights = path / RUN_WEIGHTS if path.is_dir() else path
    card = weights.parent / RUN_CARD
    if not (weights.is_file() and card.is_file()):
        raise UniactError(
            f"{path}: not a finished pretraining run (needs {RUN_WEIGHTS} and {RUN_CARD}); "
            "--checkpoint with uniact-mini takes the `out` folder of `uniact-adapt pretrain`"
        )
    try:
        config = MiniConfig(**json.loads(card.read_text())["config"]["model"])
        tensors = load_file(weights)
    except (OSError, ValueError, KeyError, TypeError, SafetensorError) as error:
        raise UniactError(f"{path}: unreadable pretraining run ({first_line(error)})") from None
    model = MiniExtractor(config)
    load_strict(model, tensors, str(weights))
    return model.eval()


class ExtractorSource(ABC):
    """One `--extractor NAME`: how that extractor loads from the command's --checkpoint / --processor."""

    name: ClassVar[str]

    @staticmethod
    @abstractmethod
    def load(checkpoint: Path | None, processor: Path | None, device: str | torch.device) -> Extractor: ...


# Listed in registration order: a new extractor is one more @register_extractor class below.
_EXTRACTORS: Registry[type[ExtractorSource]] = Registry("extractor")
register_extractor = _EXTRACTORS.register


@register_extractor
class EmbeddedMini(ExtractorSource):
    name = "uniact-mini"

    @staticmethod
    def load(checkpoint: Path | None, processor: Path | None, device: str | torch.device) -> Extractor:
        return (load_embedded() if checkpoint is None else load_pretraining_run(checkpoint)).to(device)


@register_extractor
class Official05B(ExtractorSource):
    name = "uniact-0.5b"

    @staticmethod
    def load(checkpoint: Path | None, processor: Path | None, device: str | torch.device) -> Extractor:
        if checkpoint is None:
            raise UniactError("--extractor uniact-0.5b needs --checkpoint PATH/basemodel.pt (see the README)")
        # Imported here: transformers takes seconds to import, and only this extractor needs it.
        from uniact_adapt.extractors.uniact_05b import load_uniact_05b

        dtype = torch.bfloat16 if torch.device(device).type == "cuda" else torch.float32
        return load_uniact_05b(Path(checkpoint), processor, device=device, dtype=dtype)


@register_extractor
class RandomMini(ExtractorSource):
    name = "uniact-mini-random"

    @staticmethod
    def load(checkpoint: Path | None, processor: Path | None, device: str | torch.device) -> Extractor:
        if checkpoint is not None:
            raise UniactError(f"--checkpoint is for --extractor uniact-0.5b or uniact-mini, not {RandomMini.name}")
        return random_mini().to(device)


def extractor_names() -> list[str]:
    return _EXTRACTORS.names()


def load_extractor(
    name: str = DEFAULT_EXTRACTOR, checkpoint: Path | None = None, processor: Path | None = None, device: str | torch.device = "cpu"
) -> Extractor:
    if name not in _EXTRACTORS:
        raise UniactError(f"unknown extractor {name!r}; valid: {', '.join(extractor_names())}")
    return _EXTRACTORS[name].load(checkpoint, processor, device)
