"""The official UniAct-0.5B extractor: LLaVA-OneVision-0.5B reads the primary image and the instruction;
its last prompt token's hidden state (896-d) picks a code of the universal action codebook.

The architecture is built with `transformers` from the config below (nothing is fetched from a
hub); the weights come from the released `basemodel.pt`, loaded strictly (official_keys.py maps
its transformers-4.47 names). The prompt is the official one: the processor's chat template over
one user turn holding a one-frame video and the instruction, with the generation prompt; the
processor files (tokenizer, chat template, video preprocessing at 384²) come from a local folder
the user downloaded (`llava-hf/llava-onevision-qwen2-0.5b-ov-hf`). The released MLP heads load
into this toolkit's MLPHead in heads/official.py.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Literal

import torch
from transformers import AutoProcessor, LlavaOnevisionConfig, LlavaOnevisionForConditionalGeneration
from transformers.modeling_utils import no_init_weights

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.base import Extractor
from uniact_adapt.extractors.official_keys import component_of, local_to_official, official_to_local
from uniact_adapt.extractors.vision_backbone import to_unit_float
from uniact_adapt.extractors.weights import compare_state_dict, first_line, read_torch_state_dict, shapes_of

AttentionImplementation = Literal["sdpa", "eager"]


def official_vlm_config() -> LlavaOnevisionConfig:
    """LLaVA-OneVision-0.5B as UniAct-0.5B uses it: SigLIP-so400m (26 layers used) at 384², patch 14;
    projector 1152 → 896 → 896; Qwen2-0.5B with a 152000-token vocabulary and an untied LM head."""
    return LlavaOnevisionConfig(
        vision_config={
            "model_type": "siglip_vision_model",
            "hidden_size": 1152,
            "intermediate_size": 4304,
            "num_hidden_layers": 26,
            "num_attention_heads": 16,
            "image_size": 384,
            "patch_size": 14,
            "layer_norm_eps": 1e-6,
            "hidden_act": "gelu_pytorch_tanh",
            "vision_use_head": False,
        },
        text_config={
            "model_type": "qwen2",
            "hidden_size": 896,
            "intermediate_size": 4864,
            "num_hidden_layers": 24,
            "num_attention_heads": 14,
            "num_key_value_heads": 2,
            "vocab_size": 152000,
            "max_position_embeddings": 32768,
            "rope_theta": 1000000.0,
            "rms_norm_eps": 1e-6,
            "hidden_act": "silu",
            "tie_word_embeddings": False,
        },
        image_token_index=151646,
        video_token_index=151647,
        projector_hidden_act="gelu",
        vision_feature_select_strategy="full",
        vision_feature_layer=-1,
        tie_word_embeddings=False,
    )


class UniAct05B(Extractor):
    name = "uniact-0.5b"
    # The language model's attention and MLP projections (the usual VLM LoRA recipe); SigLIP and the
    # projector stay as they are.
    lora_target_modules = r"vlm\.model\.language_model\.layers\.\d+\.(self_attn\.[qkvo]_proj|mlp\.(gate|up|down)_proj)"

    def __init__(
        self,
        vlm_config: LlavaOnevisionConfig | None = None,
        processor=None,
        attn_implementation: AttentionImplementation = "sdpa",
        dtype: torch.dtype = torch.float32,
    ):
        """Randomly initialized; use `load_uniact_05b` for the released weights. Without a
        processor only `features_from_inputs` (pre-tokenized prompts) works."""
        vlm_config = copy.deepcopy(vlm_config or official_vlm_config())  # _from_config writes into it
        super().__init__(feature_dim=vlm_config.text_config.hidden_size)
        if attn_implementation not in ("sdpa", "eager"):
            raise UniactError(f"attention implementation {attn_implementation!r}: use 'sdpa' or 'eager'")
        # Built in `dtype` rather than cast afterwards: casting would also round constant fp32
        # buffers (the RoPE frequencies) to bf16, which transformers keeps in fp32.
        self.vlm = LlavaOnevisionForConditionalGeneration._from_config(vlm_config, attn_implementation=attn_implementation, dtype=dtype)
        self.codebook.to(dtype)
        self.vision_backbone.to(dtype)
        if processor is not None:
            check_processor(processor, vlm_config)
        self.processor = processor

    def features(self, images: torch.Tensor, instructions: list[str]) -> torch.Tensor:
        return self.features_from_inputs(**self.prompt_inputs(images, instructions))

    def prompt_inputs(self, images: torch.Tensor, instructions: list[str]) -> dict[str, torch.Tensor]:
        """The official prompt of each (image, instruction), tokenized and padded as one batch."""
        if self.processor is None:
            raise UniactError("UniAct-0.5B needs the LLaVA-OneVision processor files to read instructions (--processor DIR)")
        frames = images if images.dtype == torch.uint8 else (to_unit_float(images).clamp(0, 1) * 255).round().to(torch.uint8)
        prompts = [
            self.processor.apply_chat_template(
                [{"role": "user", "content": [{"type": "video"}, {"type": "text", "text": instruction}]}],
                add_generation_prompt=True,
            )
            for instruction in instructions
        ]
        # Each sample is a one-frame video (1, 3, H, W); the processor resizes it to 384².
        batch = self.processor(text=prompts, videos=[frame[None] for frame in frames.cpu()], padding=True, return_tensors="pt")
        return {key: batch[key] for key in ("input_ids", "attention_mask", "pixel_values_videos")}

    def features_from_inputs(
        self, input_ids: torch.Tensor, attention_mask: torch.Tensor, pixel_values_videos: torch.Tensor
    ) -> torch.Tensor:
        """Last layer's hidden state (after the final norm) at each row's last real prompt token."""
        device = self.vlm.device
        output = self.vlm.model(
            input_ids=input_ids.to(device),
            attention_mask=attention_mask.to(device),
            pixel_values_videos=pixel_values_videos.to(device, self.vlm.dtype),
            use_cache=False,
        )
        last = last_real_token(attention_mask).to(device)
        return output.last_hidden_state[torch.arange(len(last), device=device), last]


def last_real_token(attention_mask: torch.Tensor) -> torch.Tensor:
    """Index of each row's last attended position; right for left and right padding alike."""
    return attention_mask.shape[1] - 1 - attention_mask.flip(dims=[1]).argmax(dim=1)


def load_processor(processor_dir: Path):
    """The LLaVA-OneVision processor (tokenizer, chat template, video preprocessing) from a local folder."""
    path = Path(processor_dir)
    if not path.is_dir():
        raise UniactError(f"{path}: processor folder not found")
    try:
        return AutoProcessor.from_pretrained(path, local_files_only=True)
    except Exception as error:  # transformers reports missing or broken files with many exception types
        raise UniactError(f"{path}: not a usable processor folder ({first_line(error)})") from None


def check_processor(processor, vlm_config: LlavaOnevisionConfig) -> None:
    """Refuse a processor whose prompts would not fit the model (another model's files, say)."""
    vision = vlm_config.vision_config
    patches = (vision.image_size // vision.patch_size) ** 2
    video_processor = getattr(processor, "video_processor", None)
    if video_processor is None or getattr(processor, "video_token_id", None) != vlm_config.video_token_index:
        raise UniactError(
            f"processor is not LLaVA-OneVision's: its video token is {getattr(processor, 'video_token_id', None)}, "
            f"the model's is {vlm_config.video_token_index}"
        )
    size = (video_processor.size.get("height"), video_processor.size.get("width"))
    if size != (vision.image_size, vision.image_size) or processor.num_image_tokens != patches:
        raise UniactError(
            f"processor prepares {size[0]}x{size[1]} videos of {processor.num_image_tokens} patches; "
            f"the model takes {vision.image_size}x{vision.image_size} with {patches}"
        )


def load_uniact_05b(
    checkpoint: Path,
    processor_dir: Path | None = None,
    *,
    device: str | torch.device = "cpu",
    dtype: torch.dtype = torch.float32,
    attn_implementation: AttentionImplementation = "sdpa",
    vlm_config: LlavaOnevisionConfig | None = None,
) -> UniAct05B:
    """The released UniAct-0.5B from a local `basemodel.pt`, in eval mode. CPU: fp32; GPU: bf16 works too.
    `vlm_config` other than the official one is for tests with small models."""
    state = read_torch_state_dict(checkpoint)
    processor = load_processor(processor_dir) if processor_dir is not None else None
    # Every weight is overwritten by the strict load below, so random initialization is skipped.
    with torch.device(device), no_init_weights():
        model = UniAct05B(vlm_config, processor, attn_implementation, dtype)
    load_official_weights(model, state, str(checkpoint))
    float_dtypes = {tensor.dtype for tensor in state.values() if tensor.is_floating_point()}
    model.weights_dtype = float_dtypes.pop() if len(float_dtypes) == 1 else None
    return model.eval()


def load_official_weights(model: UniAct05B, state: dict[str, torch.Tensor], source: str) -> None:
    """Load a state dict in the official key layout; refusals name keys the way the file spells them."""
    expected = {local_to_official(key): shape for key, shape in shapes_of(model.state_dict()).items()}
    mismatch = compare_state_dict(expected, shapes_of(state))
    if not mismatch.ok:
        raise UniactError(mismatch.message(source))
    model.load_state_dict({official_to_local(key): tensor for key, tensor in state.items()}, strict=True)


def describe_basemodel(path: Path, state: dict[str, torch.Tensor], vlm_config: LlavaOnevisionConfig | None = None) -> dict:
    """What `uniact-adapt info` reports for a released `basemodel.pt`, read into `state`: tensors,
    parameters per component and the key check against UniAct05B."""
    with torch.device("meta"):  # shapes and names only: no memory, no initialization
        model = UniAct05B(vlm_config)
    expected = {local_to_official(key): shape for key, shape in shapes_of(model.state_dict()).items()}
    parameter_names = {local_to_official(name) for name, _ in model.named_parameters()}
    mismatch = compare_state_dict(expected, shapes_of(state))
    parameters = {"extractor": 0, "codebook": 0, "backbone": 0}
    dtypes: dict[str, int] = {}
    for key, tensor in state.items():
        if key in parameter_names:
            parameters[component_of(key)] += tensor.numel()
        dtype = str(tensor.dtype).removeprefix("torch.")
        dtypes[dtype] = dtypes.get(dtype, 0) + 1
    return {
        "kind": "official UniAct-0.5B base model",
        "path": str(path),
        "tensors": len(state),
        "parameters": parameters,
        "dtypes": dtypes,
        "key_check": mismatch.summary(),
    }
