"""The universal action codebook, its temperature schedule, and the extractor interface around it
(hard / soft modes, identity, the shared vision backbone)."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.base import Extractor
from uniact_adapt.extractors.codebook import TemperatureSchedule, UniversalActionCodebook, kl_to_uniform
from uniact_adapt.extractors.vision_backbone import ResNet18Backbone


@pytest.fixture
def codebook() -> UniversalActionCodebook:
    torch.manual_seed(0)
    return UniversalActionCodebook(feature_dim=16)


def test_codebook_keeps_the_official_parameter_names_and_shapes():
    shapes = {key: tuple(t.shape) for key, t in UniversalActionCodebook(896).state_dict().items()}
    assert shapes == {"pre_proj.weight": (256, 896), "pre_proj.bias": (256,), "embed.weight": (256, 128)}


def test_hard_mode_picks_the_argmax_code_without_gradient(codebook):
    features = torch.randn(5, 16, requires_grad=True)
    action = codebook(features, "hard")
    assert torch.equal(action.code_index, action.code_logits.argmax(dim=-1))
    assert torch.equal(action.u, codebook.embed.weight[action.code_index])
    assert not action.u.requires_grad and not action.code_logits.requires_grad
    again = codebook(features, "hard")
    assert torch.equal(again.u, action.u)


def test_soft_mode_is_differentiable_and_mixes_codes(codebook):
    features = torch.randn(5, 16, requires_grad=True)
    action = codebook(features, "soft", temperature=1.0)
    action.u.sum().backward()
    assert features.grad is not None and codebook.embed.weight.grad is not None
    assert codebook.pre_proj.weight.grad.abs().sum() > 0


def test_soft_mode_temperature_moves_between_one_code_and_the_mean_code(codebook):
    features = torch.randn(4, 16) * 5
    torch.manual_seed(1)
    cold = codebook(features, "soft", temperature=1e-4)
    # Near zero temperature the Gumbel-softmax is one-hot: u* is the chosen code itself.
    torch.testing.assert_close(cold.u, codebook.embed.weight[cold.code_index].detach(), atol=1e-4, rtol=0)
    hot = codebook(features, "soft", temperature=1e4)
    mean_code = codebook.embed.weight.mean(dim=0).detach().expand(4, -1)
    torch.testing.assert_close(hot.u.detach(), mean_code, atol=1e-2, rtol=0)


def test_soft_mode_samples_gumbel_noise_even_in_eval(codebook):
    codebook.eval()
    features = torch.zeros(1, 16)
    indices = {codebook(features, "soft", temperature=1.4).code_index.item() for _ in range(20)}
    assert len(indices) > 1


def test_unknown_mode_and_bad_temperature_are_refused(codebook):
    with pytest.raises(ValueError, match="unknown codebook mode"):
        codebook(torch.zeros(1, 16), "argmax")
    with pytest.raises(ValueError, match="must be positive"):
        codebook(torch.zeros(1, 16), "soft", temperature=0.0)


def test_kl_to_uniform_is_zero_for_uniform_and_log_n_for_one_hot():
    assert kl_to_uniform(torch.zeros(3, 256)).item() == pytest.approx(0.0, abs=1e-6)
    one_hot = torch.full((2, 256), -1e4)
    one_hot[:, 7] = 0
    assert kl_to_uniform(one_hot).item() == pytest.approx(math.log(256), rel=1e-5)


def test_codebook_reports_the_kl_term_without_adding_it_anywhere(codebook):
    features = torch.randn(3, 16)
    action = codebook(features, "hard")
    assert action.kl_to_uniform.item() == pytest.approx(kl_to_uniform(codebook.pre_proj(features)).item())


def test_temperature_schedule_decays_linearly_then_holds():
    schedule = TemperatureSchedule(total_steps=10, start=2.0, end=0.5)
    seen = []
    for _ in range(12):
        seen.append(schedule.temperature)
        schedule.step()
    assert seen[0] == 2.0
    assert seen[5] == pytest.approx(1.25)
    assert seen[10] == seen[11] == 0.5
    assert TemperatureSchedule(total_steps=10, steps_done=5).temperature == pytest.approx(1.25)


@pytest.mark.parametrize("arguments", [{"total_steps": 0}, {"total_steps": 5, "end": 0.0}])
def test_temperature_schedule_refuses_impossible_settings(arguments):
    with pytest.raises(ValueError):
        TemperatureSchedule(**arguments)


class MeanColourExtractor(Extractor):
    """A minimal extractor: the feature is a linear map of the mean colour (instructions ignored)."""

    name = "mean-colour"

    def __init__(self):
        super().__init__(feature_dim=8)
        self.colour_to_feature = nn.Linear(3, 8)

    def features(self, images, instructions):
        return self.colour_to_feature(images.float().mean(dim=(2, 3)))


@pytest.fixture
def extractor() -> MeanColourExtractor:
    torch.manual_seed(0)
    return MeanColourExtractor().eval()


def test_hard_mode_keeps_no_graph_and_soft_mode_trains_the_extractor(extractor):
    images = torch.rand(2, 3, 8, 8)
    hard = extractor(images, ["a", "b"], mode="hard")
    assert hard.u.grad_fn is None and hard.code_logits.grad_fn is None
    soft = extractor(images, ["a", "b"], mode="soft", temperature=1.0)
    soft.u.sum().backward()
    assert extractor.colour_to_feature.weight.grad is not None


def test_extractor_refuses_a_batch_with_missing_instructions(extractor):
    with pytest.raises(ValueError, match="2 images but 1 instructions"):
        extractor(torch.rand(2, 3, 8, 8), ["a"])


def test_identity_fingerprints_the_weights(extractor):
    identity = extractor.identity()
    assert identity.name == "mean-colour" and len(identity.weights_sha256) == 64
    assert extractor.identity() == identity
    with torch.no_grad():
        extractor.vision_backbone.layer4[1].bn2.running_var[0] += 1  # buffers count, not only parameters
    assert extractor.identity() != identity


def test_backbone_has_timm_resnet18_names_without_classifier():
    keys = set(ResNet18Backbone().state_dict())
    assert {
        "conv1.weight",
        "bn1.running_mean",
        "bn1.num_batches_tracked",
        "layer1.0.conv2.weight",
        "layer2.0.downsample.0.weight",
        "layer4.1.bn2.bias",
    } <= keys
    assert not any(key.startswith("fc.") for key in keys)
    assert sum(p.numel() for p in ResNet18Backbone().parameters()) == 11_176_512


def test_backbone_gives_49_tokens_per_view_and_their_mean(extractor):
    views = torch.randint(0, 256, (2, 3, 3, 224, 224), dtype=torch.uint8)
    with torch.no_grad():
        features = extractor.encode_views(views)
        as_float = extractor.encode_views(views.float() / 255)
    assert features.tokens.shape == (2, 3, 49, 512)
    torch.testing.assert_close(features.pooled, features.tokens.mean(dim=(1, 2)))
    torch.testing.assert_close(as_float.tokens, features.tokens)


def test_backbone_resizes_other_image_sizes_to_224(extractor):
    with torch.no_grad():
        features = extractor.encode_views(torch.rand(1, 2, 3, 128, 160))
    assert features.tokens.shape == (1, 2, 49, 512)


def test_backbone_refuses_images_of_another_dtype_or_layout(extractor):
    with pytest.raises(UniactError, match="uint8"):
        extractor.encode_views(torch.zeros(1, 1, 3, 224, 224, dtype=torch.int32))
    with pytest.raises(UniactError, match=r"\(batch, views, 3, height, width\)"):
        extractor.encode_views(torch.zeros(1, 3, 224, 224))


def test_codebook_usage_penalty_is_zero_when_sure_and_spread_and_highest_when_collapsed():
    from uniact_adapt.extractors.codebook import FRAME_ENTROPY_WEIGHT, codebook_usage_penalty

    spread = torch.eye(256) * 50.0  # frame i is sure of code i: the batch uses every code once
    assert codebook_usage_penalty(spread).item() == pytest.approx(0.0, abs=1e-4)
    collapsed = torch.zeros(8, 256)
    collapsed[:, 3] = 50.0
    assert codebook_usage_penalty(collapsed).item() == pytest.approx(math.log(256), rel=1e-4)
    flat = codebook_usage_penalty(torch.zeros(8, 256)).item()
    assert flat == pytest.approx(FRAME_ENTROPY_WEIGHT * math.log(256), rel=1e-4)
    logits = torch.randn(16, 256, requires_grad=True)
    codebook_usage_penalty(logits).backward()
    assert logits.grad.abs().sum() > 0  # it trains the logits
