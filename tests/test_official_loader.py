"""The official UniAct-0.5B loader, on a tiny random model of the same architecture classes.

The tiny model is saved the way the released files are (transformers-4.47 key names, bf16,
`torch.save` of a flat dict), then loaded through `load_uniact_05b`; its features, code logits
and u* must equal the in-memory model's. Keys are renamed here by rules written out from the
release's documented layout, independently of the loader's own table.
"""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from tokenizers import Regex, Tokenizer, models, pre_tokenizers
from transformers import (
    LlavaOnevisionConfig,
    LlavaOnevisionImageProcessor,
    LlavaOnevisionProcessor,
    LlavaOnevisionVideoProcessor,
    PreTrainedTokenizerFast,
)

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.uniact_05b import (
    UniAct05B,
    check_processor,
    last_real_token,
    load_processor,
    load_uniact_05b,
    official_vlm_config,
)
from uniact_adapt.heads.official import describe_extractor_checkpoint, load_official_mlp_head

IMAGE_SIZE = 28  # 2×2 SigLIP patches of 14 px → pooled to 1×1 → 1 video token + 1 newline token
SPECIAL_TOKENS = ["<|im_start|>", "<|im_end|>", "<image>", "<video>", "<pad>", "<unk>"]
WORDS = [" ", "\n", "user", "assistant", "pick", "up", "the", "red", "cube", "open", "drawer"]
VOCAB = {token: index for index, token in enumerate(SPECIAL_TOKENS + WORDS)}
# A chat template of the same shape as LLaVA-OneVision's: role, media placeholders, "\n" + text.
CHAT_TEMPLATE = (
    "{% for message in messages %}{{ '<|im_start|>' + message['role'] + ' ' }}"
    "{% for content in message['content'] | selectattr('type', 'equalto', 'video') %}{{ '<video>' }}{% endfor %}"
    "{% for content in message['content'] | selectattr('type', 'equalto', 'text') %}{{ '\n' + content['text'] }}{% endfor %}"
    "{{ '<|im_end|>' }}{% endfor %}{% if add_generation_prompt %}{{ '<|im_start|>assistant\n' }}{% endif %}"
)

# The layout of basemodel.pt, as the release documents it: (current transformers prefix, official prefix).
OFFICIAL_LAYOUT = [
    ("vlm.model.vision_tower.", "ua_extractor.vision_tower."),
    ("vlm.model.multi_modal_projector.", "ua_extractor.multi_modal_projector."),
    ("vlm.model.language_model.", "ua_extractor.language_model.model."),
    ("vlm.lm_head.", "ua_extractor.language_model.lm_head."),
    ("vlm.model.image_newline", "ua_extractor.image_newline"),
    ("codebook.", "universal_actions_codebook."),
    ("vision_backbone.", "vision_backbone."),
]


def tiny_vlm_config() -> LlavaOnevisionConfig:
    return LlavaOnevisionConfig(
        vision_config={
            "model_type": "siglip_vision_model",
            "hidden_size": 32,
            "intermediate_size": 64,
            "num_hidden_layers": 2,
            "num_attention_heads": 2,
            "image_size": IMAGE_SIZE,
            "patch_size": 14,
            "vision_use_head": False,
        },
        text_config={
            "model_type": "qwen2",
            "hidden_size": 32,
            "intermediate_size": 64,
            "num_hidden_layers": 2,
            "num_attention_heads": 4,
            "num_key_value_heads": 2,
            "vocab_size": len(VOCAB),
            "tie_word_embeddings": False,
        },
        image_token_index=VOCAB["<image>"],
        video_token_index=VOCAB["<video>"],
        vision_feature_select_strategy="full",
        vision_feature_layer=-1,
        tie_word_embeddings=False,
    )


def tiny_processor(padding_side: str = "left") -> LlavaOnevisionProcessor:
    tokenizer = Tokenizer(models.WordLevel(VOCAB, unk_token="<unk>"))
    tokenizer.pre_tokenizer = pre_tokenizers.Split(Regex(r"\s"), behavior="isolated")
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=tokenizer,
        pad_token="<pad>",
        unk_token="<unk>",
        additional_special_tokens=["<|im_start|>", "<|im_end|>", "<image>", "<video>"],
        padding_side=padding_side,
    )
    size = {"height": IMAGE_SIZE, "width": IMAGE_SIZE}
    return LlavaOnevisionProcessor(
        image_processor=LlavaOnevisionImageProcessor(size=size),
        tokenizer=tokenizer,
        video_processor=LlavaOnevisionVideoProcessor(size=size, image_mean=[0.5] * 3, image_std=[0.5] * 3),
        num_image_tokens=(IMAGE_SIZE // 14) ** 2,
        vision_feature_select_strategy="full",
        chat_template=CHAT_TEMPLATE,
    )


def to_official_layout(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    renamed = {}
    for key, tensor in state.items():
        current, official = next((c, o) for c, o in OFFICIAL_LAYOUT if key.startswith(c))
        renamed[official + key[len(current) :]] = tensor.to(torch.bfloat16) if tensor.is_floating_point() else tensor
    return renamed


@pytest.fixture(scope="module")
def processor_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("processor")
    tiny_processor().save_pretrained(folder)
    return folder


@pytest.fixture(scope="module")
def reference():
    """The in-memory model, its weights rounded to bf16 as the released file stores them."""
    torch.manual_seed(0)
    model = UniAct05B(tiny_vlm_config(), tiny_processor())
    with torch.no_grad():
        for module in model.vision_backbone.modules():  # BN statistics as a trained backbone has them
            if isinstance(module, torch.nn.BatchNorm2d):
                module.running_mean.uniform_(-0.5, 0.5)
                module.running_var.uniform_(0.5, 2.0)
        for tensor in model.state_dict().values():
            tensor.copy_(tensor.to(torch.bfloat16))
    return model.eval()


@pytest.fixture(scope="module")
def official_state(reference):
    return to_official_layout(reference.state_dict())


@pytest.fixture
def save_checkpoint(tmp_path):
    def save(state: dict[str, torch.Tensor]):
        path = tmp_path / "basemodel.pt"
        torch.save(state, path)
        return path

    return save


def prompt_batch(model: UniAct05B) -> tuple[torch.Tensor, list[str]]:
    generator = torch.Generator().manual_seed(1)
    images = torch.randint(0, 256, (2, 3, 40, 50), dtype=torch.uint8, generator=generator)
    return images, ["pick up the red cube", "open the drawer"]


def test_tiny_checkpoint_has_the_released_key_names(official_state):
    for key in [
        "ua_extractor.vision_tower.vision_model.encoder.layers.0.self_attn.q_proj.weight",
        "ua_extractor.multi_modal_projector.linear_2.bias",
        "ua_extractor.language_model.model.embed_tokens.weight",
        "ua_extractor.language_model.model.layers.1.mlp.down_proj.weight",
        "ua_extractor.language_model.model.norm.weight",
        "ua_extractor.language_model.lm_head.weight",
        "ua_extractor.image_newline",
        "universal_actions_codebook.pre_proj.weight",
        "universal_actions_codebook.embed.weight",
        "vision_backbone.layer2.0.downsample.1.running_var",
        "vision_backbone.bn1.num_batches_tracked",
    ]:
        assert key in official_state
    assert official_state["universal_actions_codebook.embed.weight"].shape == (256, 128)


def test_loaded_model_reproduces_the_in_memory_model(reference, official_state, save_checkpoint, processor_dir):
    model = load_uniact_05b(save_checkpoint(official_state), processor_dir, vlm_config=tiny_vlm_config())
    images, instructions = prompt_batch(model)
    inputs = reference.prompt_inputs(images, instructions)
    assert torch.equal(model.features_from_inputs(**inputs), reference.features_from_inputs(**inputs))
    with torch.no_grad():
        loaded, expected = model(images, instructions), reference(images, instructions)
        views = images[:, None].expand(-1, 2, -1, -1, -1)
        assert torch.equal(model.encode_views(views).tokens, reference.encode_views(views).tokens)
    assert torch.equal(loaded.code_logits, expected.code_logits)
    assert torch.equal(loaded.code_index, expected.code_index)
    assert torch.equal(loaded.u, expected.u)
    assert torch.equal(loaded.u, reference.codebook.embed.weight[expected.code_index])


def test_identity_is_the_same_in_fp32_and_bf16_and_names_the_weights(official_state, save_checkpoint):
    path = save_checkpoint(official_state)
    fp32 = load_uniact_05b(path, vlm_config=tiny_vlm_config())
    bf16 = load_uniact_05b(path, vlm_config=tiny_vlm_config(), dtype=torch.bfloat16)
    assert fp32.identity() == bf16.identity()
    assert fp32.identity().name == "uniact-0.5b"
    with torch.no_grad():
        bf16.codebook.embed.weight[0, 0] += 1
    assert fp32.identity() != bf16.identity()


def test_prompt_is_the_chat_template_with_a_one_frame_video(reference):
    images, instructions = prompt_batch(reference)
    inputs = reference.prompt_inputs(images, instructions)
    video = VOCAB["<video>"]
    # one pooled patch + the newline token per one-frame video
    assert (inputs["input_ids"] == video).sum(dim=1).tolist() == [2, 2]
    assert inputs["pixel_values_videos"].shape == (2, 1, 3, IMAGE_SIZE, IMAGE_SIZE)
    last = last_real_token(inputs["attention_mask"])
    tokens = reference.processor.tokenizer.convert_ids_to_tokens(inputs["input_ids"][0, last[0] - 3 : last[0] + 1])
    assert tokens == ["<|im_end|>", "<|im_start|>", "assistant", "\n"]  # the generation prompt ends every prompt


@pytest.mark.parametrize("padding_side", ["left", "right"])
def test_feature_is_read_at_the_last_real_token_whatever_the_padding(reference, padding_side):
    processor = tiny_processor(padding_side)
    model = UniAct05B(tiny_vlm_config(), processor)
    model.load_state_dict(reference.state_dict())
    model.eval()
    images, instructions = prompt_batch(model)
    with torch.no_grad():
        batched = model.features(images, instructions)
        alone = torch.cat([model.features(images[i : i + 1], instructions[i : i + 1]) for i in range(2)])
    assert model.prompt_inputs(images, instructions)["attention_mask"].min() == 0  # the batch really is padded
    torch.testing.assert_close(batched, alone, atol=1e-5, rtol=1e-5)


def test_last_real_token_handles_both_paddings():
    mask = torch.tensor([[0, 0, 1, 1], [1, 1, 1, 0], [1, 1, 1, 1]])
    assert last_real_token(mask).tolist() == [3, 2, 3]


def test_removing_one_key_is_refused_with_its_name(official_state, save_checkpoint):
    state = dict(official_state)
    del state["ua_extractor.language_model.model.layers.1.mlp.up_proj.weight"]
    with pytest.raises(UniactError, match=r"1 missing \(ua_extractor\.language_model\.model\.layers\.1\.mlp\.up_proj\.weight\)"):
        load_uniact_05b(save_checkpoint(state), vlm_config=tiny_vlm_config())


def test_a_wrong_shape_is_refused_with_its_name(official_state, save_checkpoint):
    state = dict(official_state)
    state["universal_actions_codebook.embed.weight"] = torch.zeros(256, 127, dtype=torch.bfloat16)
    with pytest.raises(UniactError, match=r"universal_actions_codebook\.embed\.weight: file \[256, 127\], model \[256, 128\]"):
        load_uniact_05b(save_checkpoint(state), vlm_config=tiny_vlm_config())


def test_an_unexpected_key_is_refused_with_its_name(official_state, save_checkpoint):
    state = dict(official_state)
    state["ua_extractor.language_model.model.layers.2.mlp.up_proj.weight"] = torch.zeros(64, 32)
    with pytest.raises(UniactError, match=r"1 unexpected \(ua_extractor\.language_model\.model\.layers\.2\.mlp\.up_proj\.weight\)"):
        load_uniact_05b(save_checkpoint(state), vlm_config=tiny_vlm_config())


def test_current_transformers_names_are_not_silently_accepted(reference, save_checkpoint):
    # What a plain state_dict() of the installed transformers would hold: nothing maps, so nothing loads.
    with pytest.raises(UniactError, match=r"\d+ missing .* and \d+ more\); \d+ unexpected \(codebook\."):
        load_uniact_05b(save_checkpoint(reference.state_dict()), vlm_config=tiny_vlm_config())


def test_a_pickle_with_code_is_refused(tmp_path):
    path = tmp_path / "basemodel.pt"
    torch.save({"weights": torch.zeros(1), "config": LlavaOnevisionConfig}, path)
    with pytest.raises(UniactError, match="refused"):
        load_uniact_05b(path, vlm_config=tiny_vlm_config())


def test_a_damaged_file_is_refused_naming_it(tmp_path, official_state, save_checkpoint):
    path = save_checkpoint(official_state)
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(UniactError, match=f"{path}: not a readable PyTorch checkpoint"):
        load_uniact_05b(path, vlm_config=tiny_vlm_config())


def test_a_processor_for_another_image_size_is_refused():
    config = tiny_vlm_config()
    config.vision_config.image_size = 56
    with pytest.raises(UniactError, match="28x28 videos of 4 patches; the model takes 56x56 with 16"):
        check_processor(tiny_processor(), config)
    with pytest.raises(UniactError, match="video token is 3, the model's is 151647"):
        check_processor(tiny_processor(), official_vlm_config())


def test_describe_reports_components_and_the_key_check(reference, official_state, save_checkpoint):
    report = describe_extractor_checkpoint(save_checkpoint(official_state), vlm_config=tiny_vlm_config())
    assert report["tensors"] == len(official_state)
    assert report["parameters"] == {
        "extractor": sum(p.numel() for p in reference.vlm.parameters()),
        "codebook": 32 * 256 + 256 + 256 * 128,
        "backbone": 11_176_512,  # ResNet18 without classifier
    }
    assert report["dtypes"]["bfloat16"] > 0 and report["key_check"]["ok"]

    del official_state["universal_actions_codebook.pre_proj.bias"]
    report = describe_extractor_checkpoint(save_checkpoint(official_state), vlm_config=tiny_vlm_config())
    assert report["key_check"]["missing"] == ["universal_actions_codebook.pre_proj.bias"]
    assert not report["key_check"]["ok"]


def official_head_state(domain: str, generator: torch.Generator) -> dict[str, torch.Tensor]:
    shapes = {"fc1.weight": (112, 640), "fc1.bias": (112,), "fc2.weight": (28, 112), "fc2.bias": (28,)}
    return {f"interpreter.{domain}.head.{name}": torch.randn(shape, generator=generator) for name, shape in shapes.items()}


def test_official_mlp_head_file_gives_identical_outputs(tmp_path):
    generator = torch.Generator().manual_seed(2)
    state = official_head_state("libero-1-rgb", generator)
    path = tmp_path / "libero_mlp.pt"
    torch.save(state, path)
    domain, head = load_official_mlp_head(path)
    assert domain == "libero-1-rgb"
    tokens, u = torch.randn(3, 1, 49, 512, generator=generator), torch.randn(3, 128, generator=generator)
    w = {key.rsplit("head.", 1)[1]: tensor for key, tensor in state.items()}
    hidden = F.gelu(F.linear(torch.cat([tokens.mean(dim=(1, 2)), u], dim=-1), w["fc1.weight"], w["fc1.bias"]))
    expected = F.linear(hidden, w["fc2.weight"], w["fc2.bias"]).view(3, 4, 7)
    with torch.no_grad():
        torch.testing.assert_close(head(tokens, u).actions, expected, rtol=0, atol=1e-6)


def test_official_head_file_with_several_domains_needs_a_choice(tmp_path):
    generator = torch.Generator().manual_seed(3)
    path = tmp_path / "heads.pt"
    torch.save({**official_head_state("libero-1-rgb", generator), **official_head_state("bridge_dataset", generator)}, path)
    with pytest.raises(UniactError, match="choose a head domain from bridge_dataset, libero-1-rgb"):
        load_official_mlp_head(path)
    assert load_official_mlp_head(path, "bridge_dataset").domain == "bridge_dataset"
    report = describe_extractor_checkpoint(path)
    assert [(h["domain"], h["parameters"], h["action_dim"]) for h in report["heads"]] == [
        ("libero-1-rgb", 74_956, 7),
        ("bridge_dataset", 74_956, 7),
    ]


def test_a_missing_or_incomplete_processor_folder_is_refused(tmp_path):
    with pytest.raises(UniactError, match="processor folder not found"):
        load_processor(tmp_path / "absent")
    with pytest.raises(UniactError, match=f"{tmp_path}: not a usable processor folder"):
        load_processor(tmp_path)
