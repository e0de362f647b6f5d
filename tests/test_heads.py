"""MLP and ACT heads built from the head config, and the masked Huber loss."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from uniact_adapt.errors import UniactError
from uniact_adapt.heads.act import ACTHead, LatentEncoder
from uniact_adapt.heads.base import HeadOutput
from uniact_adapt.heads.checkpoint import build_head
from uniact_adapt.heads.config import ACTHeadConfig, HeadConfig, MLPHeadConfig
from uniact_adapt.heads.loss import head_loss, masked_huber_loss
from uniact_adapt.heads.mlp import MLPHead, pool_vision
from uniact_adapt.training.feature_cache import vision_mode

AIRBOT_CAMERAS = ["primary", "wrist"]
BIMANUAL_CAMERAS = ["primary", "left_wrist", "right_wrist"]
SMALL_ACT = ACTHeadConfig(d_model=64, n_heads=4, encoder_layers=1, decoder_layers=1, feedforward=128)


def inputs(batch: int, views: int, proprio_dim: int = 0, seed: int = 0):
    generator = torch.Generator().manual_seed(seed)
    tokens = torch.randn(batch, views, 49, 512, generator=generator)
    u = torch.randn(batch, 128, generator=generator)
    proprio = torch.randn(batch, proprio_dim, generator=generator) if proprio_dim else None
    return tokens, u, proprio


def parameter_count(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def test_default_mlp_head_is_the_official_640_112_28_head():
    head = MLPHead(HeadConfig(), action_dim=7)
    assert parameter_count(head) == 74_956
    assert [tuple(layer.weight.shape) for layer in head.layers] == [(112, 640), (28, 112)]
    tokens, u, _ = inputs(3, 1)
    assert head(tokens, u).actions.shape == (3, 4, 7)


def test_mlp_head_reads_the_mean_of_all_view_tokens_and_u():
    head = MLPHead(HeadConfig(backbone_cameras=AIRBOT_CAMERAS), action_dim=7).eval()
    tokens, u, _ = inputs(2, 2)
    with torch.no_grad():
        actions = head(tokens, u).actions
        shuffled = tokens.flatten(1, 2)[:, torch.randperm(98)].view(2, 2, 49, 512)
        torch.testing.assert_close(head(shuffled, u).actions, actions)  # only the mean of the tokens matters
        assert not torch.allclose(head(tokens, u + 1).actions, actions)


def test_view_mean_pooling_keeps_views_apart():
    tokens, _, _ = inputs(2, 2)
    pooled = pool_vision(tokens, "view_mean")
    torch.testing.assert_close(pooled, torch.cat([tokens[:, 0].mean(1), tokens[:, 1].mean(1)], dim=-1))
    swapped = pool_vision(tokens.flip(1), "view_mean")
    assert not torch.allclose(swapped, pooled)  # the plain mean cannot tell the views apart
    torch.testing.assert_close(pool_vision(tokens.flip(1), "mean"), pool_vision(tokens, "mean"))


def test_grid_pooling_keeps_where_each_token_is():
    tokens = torch.randn(2, 2, 9, 512)  # uniact-mini: 3×3 tokens per view, row-major
    torch.testing.assert_close(pool_vision(tokens, "grid"), tokens.flatten(1))
    official = torch.zeros(1, 1, 49, 512)  # the official backbone's 7×7 tokens
    official[0, 0, 0] = 1.0  # top-left token only
    grid = pool_vision(official, "grid").view(9, 512)
    assert grid[0, 0] > 0 and torch.count_nonzero(grid[1:]) == 0  # lands in the top-left cell alone
    with pytest.raises(UniactError, match="square layout"):
        pool_vision(torch.randn(1, 1, 8, 512), "grid")


def test_mlp_head_input_width_follows_the_pooling():
    for pooling, width in (("mean", 512), ("view_mean", 1024), ("grid", 2 * 9 * 512)):
        config = HeadConfig(backbone_cameras=AIRBOT_CAMERAS, mlp=MLPHeadConfig(vision_pooling=pooling))
        head = MLPHead(config, action_dim=7)
        assert head.layers[0].in_features == width + 128
        assert head(torch.randn(3, 2, 9, 512), torch.randn(3, 128)).actions.shape == (3, 4, 7)


def test_only_grid_pooling_needs_every_token_cached():
    assert vision_mode(HeadConfig()) == "pooled"
    assert vision_mode(HeadConfig(mlp=MLPHeadConfig(vision_pooling="view_mean"))) == "pooled"
    assert vision_mode(HeadConfig(mlp=MLPHeadConfig(vision_pooling="grid"))) == "tokens"
    assert vision_mode(HeadConfig(type="act")) == "tokens"
    assert vision_mode(HeadConfig(mlp=MLPHeadConfig(vision_pooling="grid")), backbone_trained=True) == "none"


def test_mlp_head_sizes_come_from_the_config():
    config = HeadConfig(chunk_length=8, use_proprio=True, mlp=MLPHeadConfig(hidden_sizes=[256, 64]))
    head = MLPHead(config, action_dim=14, proprio_dim=9)
    assert [tuple(layer.weight.shape) for layer in head.layers] == [(256, 649), (64, 256), (112, 64)]
    tokens, u, proprio = inputs(2, 1, proprio_dim=9)
    assert head(tokens, u, proprio).actions.shape == (2, 8, 14)


def test_default_act_head_matches_the_official_decoder_size():
    config = HeadConfig.default_for("act", AIRBOT_CAMERAS, "primary")
    head = ACTHead(config, action_dim=7, proprio_dim=7)
    assert round(parameter_count(head) / 1e5) == 211  # about 21.1 M, as the official AIRBOT ACT head
    assert isinstance(head.vision_proj, torch.nn.Identity)  # 512-wide tokens enter unprojected
    layer = head.transformer.encoder.layers[0]
    assert (layer.self_attn.num_heads, layer.linear1.out_features, layer.dropout.p) == (8, 2048, 0.0)
    assert (len(head.transformer.encoder.layers), len(head.transformer.decoder.layers)) == (4, 2)
    tokens, u, proprio = inputs(2, 2, proprio_dim=7)
    with torch.no_grad():
        # The official decoder's sizes, with the 16-step chunks that new-robot's ACT heads default to.
        assert head(tokens, u, proprio).actions.shape == (2, 16, 7)


def test_act_head_decodes_bimanual_14d_actions_from_three_views():
    config = HeadConfig(type="act", backbone_cameras=BIMANUAL_CAMERAS, use_proprio=True, act=SMALL_ACT)
    head = build_head(config, action_dim=14, proprio_dim=14).eval()
    assert isinstance(head, ACTHead) and isinstance(head.vision_proj, torch.nn.Linear)
    tokens, u, proprio = inputs(2, 3, proprio_dim=14)
    with torch.no_grad():
        actions = head(tokens, u, proprio).actions
        assert actions.shape == (2, 4, 14)
        assert not torch.allclose(head(tokens, u, proprio + 1).actions, actions)  # proprio is read
        assert not torch.allclose(head(tokens.flip(1), u, proprio).actions, actions)  # views are told apart


def test_act_head_without_proprio_has_no_proprio_input():
    head = ACTHead(HeadConfig(type="act", act=SMALL_ACT), action_dim=7, proprio_dim=7)
    assert head.proprio_proj is None and head.proprio_dim == 0
    tokens, u, _ = inputs(1, 1)
    assert head(tokens, u).actions.shape == (1, 4, 7)


def test_cvae_gives_a_kl_term_in_training_and_a_zero_latent_at_inference():
    config = HeadConfig(type="act", use_proprio=True, act=SMALL_ACT.model_copy(update={"use_cvae": True}))
    torch.manual_seed(0)
    head = ACTHead(config, action_dim=7, proprio_dim=7)
    tokens, u, proprio = inputs(2, 1, proprio_dim=7)
    output = head(tokens, u, proprio, target_actions=torch.randn(2, 4, 7), past_episode_end=torch.zeros(2, 4, dtype=torch.bool))
    assert output.kl is not None and output.kl.item() >= 0
    head.eval()
    with torch.no_grad():
        first, second = head(tokens, u, proprio), head(tokens, u, proprio)
    assert first.kl is None and torch.equal(first.actions, second.actions)


def test_cvae_encoder_ignores_actions_past_the_episode_end():
    config = HeadConfig(type="act", use_proprio=True, act=SMALL_ACT.model_copy(update={"use_cvae": True}))
    encoder = LatentEncoder(config, action_dim=7, proprio_dim=7).eval()
    actions, proprio = torch.randn(1, 4, 7), torch.randn(1, 7)
    padded = torch.tensor([[False, False, True, True]])
    changed = actions.clone()
    changed[:, 2:] = 100.0
    with torch.no_grad():
        for a, b in zip(encoder(actions, proprio, padded), encoder(changed, proprio, padded)):
            torch.testing.assert_close(a, b)
        assert not torch.allclose(encoder(actions, proprio, None)[0], encoder(changed, proprio, None)[0])


def test_heads_refuse_inputs_of_another_shape():
    head = MLPHead(HeadConfig(backbone_cameras=AIRBOT_CAMERAS), action_dim=7)
    tokens, u, _ = inputs(1, 1)
    with pytest.raises(UniactError, match="2 views"):
        head(tokens, u)
    act = ACTHead(HeadConfig(type="act", use_proprio=True, act=SMALL_ACT), action_dim=7, proprio_dim=7)
    with pytest.raises(UniactError, match=r"proprio of shape \(batch, 7\), got None"):
        act(tokens, u)
    with pytest.raises(UniactError, match="robot has no proprio"):
        MLPHead(HeadConfig(use_proprio=True), action_dim=7, proprio_dim=0)


def test_huber_loss_counts_real_zero_actions():
    predicted = torch.full((1, 4, 7), 0.05)
    target = torch.zeros(1, 4, 7)  # an idle step of a delta interface: a real action, not padding
    loss = masked_huber_loss(predicted, target, torch.zeros(1, 4, dtype=torch.bool))
    assert loss.item() == pytest.approx(0.5 * 0.05**2)


def test_huber_loss_drops_only_steps_past_the_episode_end():
    generator = torch.Generator().manual_seed(0)
    predicted, target = torch.randn(2, 4, 3, generator=generator), torch.randn(2, 4, 3, generator=generator)
    past_end = torch.tensor([[False, False, True, True], [False, False, False, False]])
    loss = masked_huber_loss(predicted, target, past_end, delta=0.1)
    valid = ~past_end
    expected = F.huber_loss(predicted[valid], target[valid], delta=0.1)  # mean over the 6 valid steps × 3 dims
    assert loss.item() == pytest.approx(expected.item())
    moved = predicted.clone()
    moved[past_end] += 50.0
    assert masked_huber_loss(moved, target, past_end, delta=0.1).item() == pytest.approx(loss.item())


def test_huber_loss_of_a_fully_padded_batch_is_zero():
    loss = masked_huber_loss(torch.ones(1, 4, 7), torch.zeros(1, 4, 7), torch.ones(1, 4, dtype=torch.bool))
    assert loss.item() == 0.0


def test_head_loss_uses_the_configured_delta_and_kl_weight():
    config = HeadConfig(huber_delta=1.0, act=ACTHeadConfig(kl_weight=2.0))
    output = HeadOutput(actions=torch.full((1, 4, 7), 0.5), kl=torch.tensor(3.0))
    loss = head_loss(output, torch.zeros(1, 4, 7), torch.zeros(1, 4, dtype=torch.bool), config)
    assert loss.action.item() == pytest.approx(0.125)  # 0.5 · 0.5², inside delta 1.0
    assert loss.total.item() == pytest.approx(0.125 + 2.0 * 3.0)
    without_kl = head_loss(HeadOutput(actions=output.actions), torch.zeros(1, 4, 7), torch.zeros(1, 4, dtype=torch.bool), config)
    assert without_kl.kl is None and without_kl.total is without_kl.action
