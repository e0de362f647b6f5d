"""Head checkpoints: a folder of heads, each `<name>.safetensors` (weights) + `<name>.json` (metadata).

The JSON says everything needed to rebuild and use the head without the workspace that trained
it: head config, robot, control interface, action names, input shapes, normalization mode and
statistics, and which extractor produced its inputs. Several heads (robots × interfaces) share
one folder and are selected by name. Writes are atomic; loads are validated and strict.

The JSON records the SHA-256 of the weights file (`weights_sha256`, beside the metadata proper),
and a load refuses weights of another hash: the two files are replaced one after the other, and a
save cut short between them must never pair new weights with old normalization (or the reverse).
Heads saved before the hash was recorded load unchecked.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Literal, NamedTuple

import pydantic
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file

from uniact_adapt.config import StrictModel, parse_model, write_safetensors_atomic, write_text_atomic
from uniact_adapt.data.normalization import Normalization
from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.base import ExtractorIdentity
from uniact_adapt.extractors.lora import ExtractorLoraSpec
from uniact_adapt.extractors.registry import file_sha256
from uniact_adapt.extractors.weights import first_line, load_strict
from uniact_adapt.heads import act, mlp  # noqa: F401  (registers the built-in heads)
from uniact_adapt.heads.base import Head, head_class
from uniact_adapt.heads.config import HeadConfig
from uniact_adapt.interfaces.raw import RAW_INTERFACE, ActionBounds

FORMAT_VERSION = 1
WEIGHTS_SUFFIX = ".safetensors"
METADATA_SUFFIX = ".json"
WEIGHTS_HASH_FIELD = "weights_sha256"  # in the JSON file, not a HeadMetadata field: it describes the file pair
_HEAD_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def build_head(config: HeadConfig, action_dim: int, proprio_dim: int = 0) -> Head:
    """A freshly initialized head of the config's type for a robot with these action and proprio sizes."""
    return head_class(config.type)(config, action_dim, proprio_dim)


class HeadInputs(StrictModel):
    num_views: pydantic.PositiveInt  # backbone views, in head.backbone_cameras order
    proprio_dim: pydantic.NonNegativeInt  # 0 when the head does not read proprio


class HeadMetadata(StrictModel):
    """The JSON half of a head checkpoint."""

    format_version: Literal[1] = FORMAT_VERSION
    robot: str = pydantic.Field(min_length=1)
    interface: str = pydantic.Field(min_length=1)
    action_names: list[str] = pydantic.Field(min_length=1)
    chunk_length: pydantic.PositiveInt
    inputs: HeadInputs
    head: HeadConfig
    normalization: Normalization
    extractor: ExtractorIdentity
    # "extractor": the head reads the extractor's frozen vision backbone; "fine-tuned": it was
    # trained with its own copy (`train --train-vision-backbone`), stored in the head's weights file.
    vision_backbone: Literal["extractor", "fine-tuned"] = "extractor"
    # False: trained with `--no-universal-action` (an ablation); the head is fed zeros for u*.
    universal_action: bool = True
    # Set when the head was trained with LoRA adapters on the extractor: u* comes from the adapted extractor.
    extractor_lora: ExtractorLoraSpec | None = None
    # Interface raw only: the per-dimension limits the safety envelope clips its actions to, measured
    # on the training actions (uniact_adapt.interfaces.raw).
    action_bounds: ActionBounds | None = None
    # Set when features.yaml mapped the dataset's state (`state_dimensions`): the training dataset's
    # state dimension names, in its order. An exported policy reads the robot's state in them and
    # writes its joint command back in them (uniact_adapt.data.features).
    recorded_state_names: list[str] | None = None

    @classmethod
    def for_head(
        cls,
        head: Head,
        *,
        robot: str,
        interface: str,
        action_names: list[str],
        normalization: Normalization,
        extractor: ExtractorIdentity,
        action_bounds: ActionBounds | None = None,
        recorded_state_names: list[str] | None = None,
    ) -> HeadMetadata:
        """Metadata whose shapes and config are read off the head itself."""
        return cls(
            robot=robot,
            interface=interface,
            action_names=action_names,
            chunk_length=head.config.chunk_length,
            inputs=_inputs_of(head),
            head=head.config,
            normalization=normalization,
            extractor=extractor,
            action_bounds=action_bounds,
            recorded_state_names=recorded_state_names,
        )

    @pydantic.model_validator(mode="after")
    def _consistent(self) -> HeadMetadata:
        if len(set(self.action_names)) != len(self.action_names):
            raise ValueError("action_names: a name is listed twice")
        if self.chunk_length != self.head.chunk_length:
            raise ValueError(f"chunk_length {self.chunk_length} differs from head.chunk_length {self.head.chunk_length}")
        if self.inputs.num_views != len(self.head.backbone_cameras):
            raise ValueError(
                f"inputs.num_views {self.inputs.num_views} differs from the {len(self.head.backbone_cameras)} head.backbone_cameras"
            )
        if (self.inputs.proprio_dim > 0) != self.head.use_proprio:
            raise ValueError(f"inputs.proprio_dim {self.inputs.proprio_dim} does not fit head.use_proprio {self.head.use_proprio}")
        if (self.interface == RAW_INTERFACE) != (self.action_bounds is not None):
            raise ValueError("action_bounds are stored with interface raw, and only with it")
        if self.action_bounds is not None and len(self.action_bounds.lower) != len(self.action_names):
            raise ValueError(f"action_bounds has {len(self.action_bounds.lower)} values for {len(self.action_names)} action dimensions")
        if self.recorded_state_names is not None:
            names = self.recorded_state_names
            if not names or not all(names):
                raise ValueError("recorded_state_names: a list of non-empty names")
            if len(set(names)) != len(names):
                raise ValueError("recorded_state_names: a name is listed twice")
            if self.interface == RAW_INTERFACE:
                raise ValueError("recorded_state_names: interface raw reads the state as recorded, it maps no names")
        for group, stats, size in [
            ("action", self.normalization.action, len(self.action_names)),
            ("proprio", self.normalization.proprio, self.inputs.proprio_dim),
        ]:
            for stat, values in stats.items():
                if len(values) != size:
                    raise ValueError(f"normalization.{group}.{stat} has {len(values)} values for {size} dimensions")
        return self


BACKBONE_PREFIX = "vision_backbone."
EXTRACTOR_LORA_PREFIX = "extractor_lora."


class LoadedHead(NamedTuple):
    head: Head
    metadata: HeadMetadata
    vision_backbone_state: dict[str, torch.Tensor] | None = None  # the fine-tuned backbone, if the head has one


def save_head(
    folder: Path,
    name: str,
    head: Head,
    metadata: HeadMetadata,
    vision_backbone: torch.nn.Module | None = None,
    extractor_lora: torch.nn.Module | None = None,
) -> None:
    """Write head `name` into `folder` (created if needed), replacing a head of that name; a
    fine-tuned vision backbone and extractor LoRA adapters go into the same weights file."""
    _check_name(name)
    if (metadata.head, metadata.inputs, len(metadata.action_names)) != (head.config, _inputs_of(head), head.action_dim):
        raise UniactError(f"head {name!r}: metadata does not describe this head (build it with HeadMetadata.for_head)")
    if (vision_backbone is not None) != (metadata.vision_backbone == "fine-tuned"):
        raise UniactError(f"head {name!r}: metadata.vision_backbone is {metadata.vision_backbone!r}, which does not fit the backbone given")
    if (extractor_lora is not None) != (metadata.extractor_lora is not None):
        raise UniactError(f"head {name!r}: metadata.extractor_lora does not fit the extractor adapters given")
    folder = Path(folder)
    state = dict(head.state_dict())
    if vision_backbone is not None:
        state |= {BACKBONE_PREFIX + key: value for key, value in vision_backbone.state_dict().items()}
    if extractor_lora is not None:
        state |= {EXTRACTOR_LORA_PREFIX + key: value for key, value in extractor_lora.state_dict().items()}
    tensors = {key: tensor.detach().cpu().contiguous() for key, tensor in state.items()}
    # Staged weights, then the JSON naming their hash, then the weights renamed in place. Cut short
    # before the JSON, the old pair is intact; after it, the JSON's hash fits no weights there, which
    # loading refuses (a new head's JSON alone is not listed): never a loadable mix.
    weights_path = folder / f"{name}{WEIGHTS_SUFFIX}"
    staged = folder / f".{name}{WEIGHTS_SUFFIX}.staged"
    write_safetensors_atomic(tensors, staged)
    record = {**metadata.model_dump(mode="json"), WEIGHTS_HASH_FIELD: file_sha256(staged)}
    write_text_atomic(folder / f"{name}{METADATA_SUFFIX}", json.dumps(record, indent=2) + "\n")
    os.replace(staged, weights_path)


def list_heads(folder: Path) -> list[str]:
    """Names of the complete heads (both files present) in a checkpoint folder, sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(
        path.stem
        for path in folder.glob(f"*{METADATA_SUFFIX}")
        if _HEAD_NAME.match(path.stem) and (folder / f"{path.stem}{WEIGHTS_SUFFIX}").is_file()
    )


def load_metadata(folder: Path, name: str) -> HeadMetadata:
    return _read_metadata(folder, name)[0]


def _read_metadata(folder: Path, name: str) -> tuple[HeadMetadata, str | None]:
    """The metadata and the weights hash the JSON records (None in heads saved before it was)."""
    path = Path(folder) / f"{name}{METADATA_SUFFIX}"
    _check_present(Path(folder), name)
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise UniactError(f"{path}: not valid JSON ({error})") from None
    recorded = data.pop(WEIGHTS_HASH_FIELD, None) if isinstance(data, dict) else None
    return parse_model(HeadMetadata, data, str(path)), recorded


def _read_weights(folder: Path, name: str, device: str | torch.device) -> tuple[HeadMetadata, dict[str, torch.Tensor], Path, str | None]:
    """Metadata, tensors, the weights file and the hash the JSON records for it."""
    metadata, recorded = _read_metadata(folder, name)
    path = Path(folder) / f"{name}{WEIGHTS_SUFFIX}"
    try:
        return metadata, load_file(path, device=str(device)), path, recorded
    except (SafetensorError, OSError) as error:
        raise UniactError(f"{path}: not a readable safetensors file ({first_line(error)})") from None


def _check_pair(path: Path, recorded: str | None) -> None:
    """Refuse weights other than those the JSON was saved with (after the more specific checks)."""
    if recorded is not None and file_sha256(path) != recorded:
        raise UniactError(
            f"{path}: these weights are not the ones {path.with_suffix(METADATA_SUFFIX).name} was saved with "
            f"({WEIGHTS_HASH_FIELD} differs): the head's save was cut short; save it again (`train --resume` with the "
            f"same options finishes it) or retrain it"
        )


def _with_prefix(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {k.removeprefix(prefix): v for k, v in tensors.items() if k.startswith(prefix)}


def load_head(folder: Path, name: str, device: str | torch.device = "cpu") -> LoadedHead:
    """Rebuild head `name` of `folder` from its metadata and load its weights strictly."""
    metadata, tensors, path, recorded = _read_weights(folder, name, device)
    head = build_head(metadata.head, len(metadata.action_names), metadata.inputs.proprio_dim).to(device)
    backbone = _with_prefix(tensors, BACKBONE_PREFIX)
    if bool(backbone) != (metadata.vision_backbone == "fine-tuned"):
        raise UniactError(
            f"{path}: fine-tuned backbone weights are {'present' if backbone else 'missing'}, "
            f"but the JSON says vision_backbone {metadata.vision_backbone!r}"
        )
    adapters = _with_prefix(tensors, EXTRACTOR_LORA_PREFIX)
    if bool(adapters) != (metadata.extractor_lora is not None):
        raise UniactError(
            f"{path}: extractor LoRA weights are {'present' if adapters else 'missing'}, "
            f"but the JSON {'has no' if metadata.extractor_lora is None else 'has an'} extractor_lora entry"
        )
    load_strict(head, {k: v for k, v in tensors.items() if not k.startswith((BACKBONE_PREFIX, EXTRACTOR_LORA_PREFIX))}, str(path))
    _check_pair(path, recorded)
    return LoadedHead(head=head.eval(), metadata=metadata, vision_backbone_state=backbone or None)


def load_extractor_lora_state(folder: Path, name: str, device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """The extractor LoRA adapters of head `name` (for `ExtractorLora.load_state_dict`); load_head
    has checked that they are there. Kept out of LoadedHead, whose three fields callers unpack."""
    return _with_prefix(_read_weights(folder, name, device)[1], EXTRACTOR_LORA_PREFIX)


def is_head_checkpoint(path: Path) -> bool:
    """A folder (of heads), or one head's `.json` / `.safetensors` file with its partner beside it."""
    path = Path(path)
    if path.is_dir():
        return True
    partner = {METADATA_SUFFIX: WEIGHTS_SUFFIX, WEIGHTS_SUFFIX: METADATA_SUFFIX}.get(path.suffix)
    return partner is not None and path.with_suffix(partner).is_file()


def describe_head_checkpoint(path: Path) -> dict:
    """What `uniact-adapt info` reports for a head folder or one head's file; every head is loaded, so
    a damaged one is an error here too."""
    path = Path(path)
    folder, names = (path, list_heads(path)) if path.is_dir() else (path.parent, [path.stem])
    if not names:
        raise UniactError(f"{path}: no heads in this folder (a head is a <name>.json + <name>.safetensors pair)")
    heads = []
    for name in names:
        head, metadata, _ = load_head(folder, name)
        heads.append(
            {
                "name": name,
                "robot": metadata.robot,
                "interface": metadata.interface,
                "type": metadata.head.type,
                "action_names": metadata.action_names,
                "chunk_length": metadata.chunk_length,
                "num_views": metadata.inputs.num_views,
                "proprio_dim": metadata.inputs.proprio_dim,
                "parameters": sum(parameter.numel() for parameter in head.parameters()),
                "normalization": metadata.normalization.mode,
                "extractor": metadata.extractor.model_dump(),
                **({"action_bounds": metadata.action_bounds.model_dump()} if metadata.action_bounds is not None else {}),
                **({"recorded_state_names": metadata.recorded_state_names} if metadata.recorded_state_names is not None else {}),
            }
        )
    return {"kind": "head checkpoint", "folder": str(folder), "heads": heads}


def _inputs_of(head: Head) -> HeadInputs:
    return HeadInputs(num_views=head.num_views, proprio_dim=head.proprio_dim)


def _check_name(name: str) -> None:
    if not _HEAD_NAME.match(name):
        raise UniactError(f"head name {name!r}: use letters, digits, '_', '-' and '.', starting with a letter or digit")


def _check_present(folder: Path, name: str) -> None:
    if not folder.is_dir():
        raise UniactError(f"{folder}: head checkpoint folder not found")
    available = list_heads(folder)
    if name not in available:
        listed = ", ".join(available) if available else "none"
        raise UniactError(f"{folder}: no head named {name!r} (available: {listed})")
