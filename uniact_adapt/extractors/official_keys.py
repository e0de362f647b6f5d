"""Key names of the official UniAct release files and the module names they load into here.

`basemodel.pt` was saved with transformers 4.47, whose LlavaOnevisionForConditionalGeneration
held `vision_tower`, `multi_modal_projector`, `image_newline` and a whole Qwen2ForCausalLM
(`language_model.model.*`, `language_model.lm_head`) directly. From transformers 4.52 the
first three and the bare Qwen2Model live under `model.` and the LM head at the top level
(only `from_pretrained` renames old keys; `load_state_dict` does not). The table below maps
the old names onto the installed (4.57) names of `UniAct05B`'s modules.
"""

from __future__ import annotations

import re

# (official prefix, UniAct05B prefix, component), first match wins. Renaming is prefix-for-prefix,
# so the same table maps both ways.
BASEMODEL_PREFIXES = (
    ("ua_extractor.vision_tower.", "vlm.model.vision_tower.", "extractor"),
    ("ua_extractor.multi_modal_projector.", "vlm.model.multi_modal_projector.", "extractor"),
    ("ua_extractor.language_model.model.", "vlm.model.language_model.", "extractor"),
    ("ua_extractor.language_model.lm_head.", "vlm.lm_head.", "extractor"),
    ("ua_extractor.image_newline", "vlm.model.image_newline", "extractor"),
    ("universal_actions_codebook.", "codebook.", "codebook"),
    ("vision_backbone.", "vision_backbone.", "backbone"),
)


def official_to_local(key: str) -> str | None:
    """The UniAct05B name of a `basemodel.pt` key; None for a key no rule covers."""
    for official, local, _ in BASEMODEL_PREFIXES:
        if key.startswith(official):
            return local + key[len(official) :]
    return None


def local_to_official(key: str) -> str:
    for official, local, _ in BASEMODEL_PREFIXES:
        if key.startswith(local):
            return official + key[len(local) :]
    raise KeyError(f"no official name for module key {key!r}")


def component_of(official_key: str) -> str:
    """Which part of UniAct a `basemodel.pt` key belongs to: extractor, codebook or backbone."""
    for official, _, component in BASEMODEL_PREFIXES:
        if official_key.startswith(official):
            return component
    raise KeyError(f"{official_key!r} is not a key of the official layout")


# Official head files: `interpreter.<domain>.head.fc1.*` and `.fc2.*` of one MLP per domain
# (domains such as "libero-1-rgb" and "bridge_dataset" hold no dots).
_HEAD_KEY = re.compile(r"^interpreter\.(?P<domain>[^.]+)\.head\.fc(?P<layer>\d+)\.(?P<param>weight|bias)$")


def parse_head_key(key: str) -> tuple[str, str] | None:
    """(domain, MLPHead key) of an official head key, e.g. fc1.weight → layers.0.weight; None if it is not one."""
    match = _HEAD_KEY.match(key)
    if match is None:
        return None
    return match["domain"], f"layers.{int(match['layer']) - 1}.{match['param']}"


def is_head_file(keys: list[str]) -> bool:
    """Whether an official `.pt` holds decoder heads (libero_mlp.pt, bridge_mlp.pt) rather than the base model."""
    return bool(keys) and all(key.startswith("interpreter.") for key in keys)
