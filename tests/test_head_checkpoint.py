"""Head checkpoints: safetensors + JSON per head, several heads per folder, strict and validated loads."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import save_file

from uniact_adapt.errors import ConfigError, UniactError
from uniact_adapt.extractors.base import ExtractorIdentity
from uniact_adapt.extractors.weights import describe_safetensors
from uniact_adapt.heads.checkpoint import (
    HeadMetadata,
    Normalization,
    build_head,
    describe_head_checkpoint,
    is_head_checkpoint,
    list_heads,
    load_head,
    save_head,
)
from uniact_adapt.heads.config import ACTHeadConfig, HeadConfig

EXTRACTOR = ExtractorIdentity(name="uniact-0.5b", weights_sha256="ab" * 32)
ARM = ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]
SMALL_ACT = ACTHeadConfig(d_model=32, n_heads=4, encoder_layers=1, decoder_layers=1, feedforward=64)


def mlp_head(action_names=ARM):
    torch.manual_seed(0)
    head = build_head(HeadConfig(), action_dim=len(action_names))
    normalization = Normalization(mode="mean_std", action={"mean": [0.0] * len(action_names), "std": [1.0] * len(action_names)})
    return head, HeadMetadata.for_head(
        head, robot="airbot", interface="rel_eef", action_names=list(action_names), normalization=normalization, extractor=EXTRACTOR
    )


def act_head():
    torch.manual_seed(1)
    names = [f"{arm}_{name}" for arm in ("left", "right") for name in ARM]
    config = HeadConfig(type="act", backbone_cameras=["primary", "left_wrist", "right_wrist"], use_proprio=True, act=SMALL_ACT)
    head = build_head(config, action_dim=14, proprio_dim=14)
    normalization = Normalization(
        mode="min_max", action={"min": [-1.0] * 14, "max": [1.0] * 14}, proprio={"mean": [0.0] * 14, "std": [2.0] * 14}
    )
    return head, HeadMetadata.for_head(
        head, robot="airbot_bimanual", interface="abs_joint", action_names=names, normalization=normalization, extractor=EXTRACTOR
    )


def outputs(head, views, proprio_dim=0):
    generator = torch.Generator().manual_seed(5)
    tokens, u = torch.randn(2, views, 49, 512, generator=generator), torch.randn(2, 128, generator=generator)
    proprio = torch.randn(2, proprio_dim, generator=generator) if proprio_dim else None
    with torch.no_grad():
        return head.eval()(tokens, u, proprio).actions


def test_heads_round_trip_with_identical_outputs_and_metadata(tmp_path):
    mlp, mlp_metadata = mlp_head()
    act, act_metadata = act_head()
    save_head(tmp_path, "airbot-rel_eef", mlp, mlp_metadata)
    save_head(tmp_path, "airbot_bimanual-abs_joint", act, act_metadata)
    assert list_heads(tmp_path) == ["airbot-rel_eef", "airbot_bimanual-abs_joint"]

    loaded, metadata, _ = load_head(tmp_path, "airbot-rel_eef")
    assert metadata == mlp_metadata
    assert torch.equal(outputs(loaded, 1), outputs(mlp, 1))
    loaded, metadata, _ = load_head(tmp_path, "airbot_bimanual-abs_joint")
    assert metadata == act_metadata and metadata.inputs.proprio_dim == 14 and metadata.inputs.num_views == 3
    assert torch.equal(outputs(loaded, 3, 14), outputs(act, 3, 14))


def test_json_holds_everything_a_user_needs_to_read(tmp_path):
    head, metadata = mlp_head()
    save_head(tmp_path, "h", head, metadata)
    data = json.loads((tmp_path / "h.json").read_text())
    assert data["format_version"] == 1
    assert (data["robot"], data["interface"], data["chunk_length"]) == ("airbot", "rel_eef", 4)
    assert data["action_names"] == ARM and data["inputs"] == {"num_views": 1, "proprio_dim": 0}
    assert data["normalization"]["mode"] == "mean_std" and len(data["normalization"]["action"]["std"]) == 7
    assert data["extractor"] == {"name": "uniact-0.5b", "weights_sha256": "ab" * 32}
    assert data["head"]["mlp"]["hidden_sizes"] == [112]


def test_saving_again_replaces_the_head_atomically(tmp_path):
    head, metadata = mlp_head()
    save_head(tmp_path, "h", head, metadata)
    with torch.no_grad():
        head.layers[0].bias += 1
    save_head(tmp_path, "h", head, metadata)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.json", "h.safetensors"]  # no temporary files left
    assert torch.equal(load_head(tmp_path, "h").head.layers[0].bias, head.layers[0].bias)


def test_an_unknown_name_lists_the_available_heads(tmp_path):
    head, metadata = mlp_head()
    save_head(tmp_path, "airbot-rel_eef", head, metadata)
    save_head(tmp_path, "airbot-abs_joint", head, metadata)
    with pytest.raises(UniactError, match=r"no head named 'franka' \(available: airbot-abs_joint, airbot-rel_eef\)"):
        load_head(tmp_path, "franka")


def test_a_head_without_its_weights_file_is_not_listed(tmp_path):
    head, metadata = mlp_head()
    save_head(tmp_path, "h", head, metadata)
    (tmp_path / "h.safetensors").unlink()
    assert list_heads(tmp_path) == []
    with pytest.raises(UniactError, match=r"available: none"):
        load_head(tmp_path, "h")


def test_a_truncated_weights_file_is_an_error_naming_it(tmp_path):
    head, metadata = mlp_head()
    save_head(tmp_path, "h", head, metadata)
    weights = tmp_path / "h.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(UniactError, match=f"{weights}: not a readable safetensors file"):
        load_head(tmp_path, "h")


def test_a_corrupted_json_is_an_error_naming_it(tmp_path):
    head, metadata = mlp_head()
    save_head(tmp_path, "h", head, metadata)
    path = tmp_path / "h.json"
    path.write_text(path.read_text()[:50])
    with pytest.raises(UniactError, match=f"{path}: not valid JSON"):
        load_head(tmp_path, "h")


def test_a_json_field_of_the_wrong_type_names_the_file_and_field(tmp_path):
    head, metadata = mlp_head()
    save_head(tmp_path, "h", head, metadata)
    path = tmp_path / "h.json"
    data = json.loads(path.read_text())
    data["head"]["chunk_length"] = "four"
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=f"{path}: head.chunk_length"):
        load_head(tmp_path, "h")


def test_an_edited_config_that_no_longer_fits_the_weights_is_refused(tmp_path):
    head, metadata = mlp_head()
    save_head(tmp_path, "h", head, metadata)
    path = tmp_path / "h.json"
    data = json.loads(path.read_text())
    data["head"]["mlp"]["hidden_sizes"] = [64]  # the weights were trained with 112
    path.write_text(json.dumps(data))
    with pytest.raises(UniactError, match=r"h\.safetensors: .*wrong shape \(layers\.0\.bias: file \[112\], model \[64\]"):
        load_head(tmp_path, "h")


def test_a_weights_file_missing_a_tensor_is_refused_naming_it(tmp_path):
    head, metadata = mlp_head()
    save_head(tmp_path, "h", head, metadata)
    save_file({key: value for key, value in head.state_dict().items() if key != "layers.1.bias"}, tmp_path / "h.safetensors")
    with pytest.raises(UniactError, match=r"h\.safetensors: weights do not fit the model: 1 missing \(layers\.1\.bias\)"):
        load_head(tmp_path, "h")


def test_metadata_must_agree_with_itself():
    head, metadata = mlp_head()
    data = metadata.model_dump()
    data["normalization"]["action"]["std"] = [1.0] * 6
    with pytest.raises(ValueError, match=r"normalization\.action\.std has 6 values for 7 dimensions"):
        HeadMetadata.model_validate(data)
    data = metadata.model_dump()
    data["inputs"]["num_views"] = 2
    with pytest.raises(ValueError, match="inputs.num_views 2 differs"):
        HeadMetadata.model_validate(data)


def test_recorded_state_names_are_optional_and_validated(tmp_path):
    head, metadata = mlp_head()
    assert metadata.recorded_state_names is None and "recorded_state_names" in metadata.model_dump()
    names = ["joint6.pos", "joint5.pos", "gripper.pos"]
    named = HeadMetadata.model_validate({**metadata.model_dump(), "recorded_state_names": names})
    save_head(tmp_path, "h", head, named)
    assert load_head(tmp_path, "h").metadata.recorded_state_names == names
    with pytest.raises(ValueError, match="recorded_state_names: a name is listed twice"):
        HeadMetadata.model_validate({**metadata.model_dump(), "recorded_state_names": ["a", "a"]})
    with pytest.raises(ValueError, match="recorded_state_names: a list of non-empty names"):
        HeadMetadata.model_validate({**metadata.model_dump(), "recorded_state_names": []})


def test_metadata_of_another_head_is_refused_when_saving(tmp_path):
    head, _ = mlp_head()
    _, other = act_head()
    with pytest.raises(UniactError, match="metadata does not describe this head"):
        save_head(tmp_path, "h", head, other)
    with pytest.raises(UniactError, match="head name"):
        save_head(tmp_path, "../escape", head, mlp_head()[1])


def test_describe_lists_every_head_of_a_folder_or_one_file(tmp_path):
    mlp, mlp_metadata = mlp_head()
    act, act_metadata = act_head()
    save_head(tmp_path, "a", mlp, mlp_metadata)
    save_head(tmp_path, "b", act, act_metadata)
    assert is_head_checkpoint(tmp_path) and is_head_checkpoint(tmp_path / "a.json")
    report = describe_head_checkpoint(tmp_path)
    assert [h["name"] for h in report["heads"]] == ["a", "b"]
    first = report["heads"][0]
    assert (first["robot"], first["interface"], first["type"], first["chunk_length"]) == ("airbot", "rel_eef", "mlp", 4)
    assert first["parameters"] == 74_956 and first["normalization"] == "mean_std"
    assert first["extractor"]["name"] == "uniact-0.5b" and first["action_names"] == ARM
    assert [h["name"] for h in describe_head_checkpoint(tmp_path / "b.safetensors")["heads"]] == ["b"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(UniactError, match="no heads in this folder"):
        describe_head_checkpoint(empty)


def test_describe_a_plain_safetensors_weights_file(tmp_path):
    path = tmp_path / "extractor.safetensors"
    save_file(
        {"codebook.embed.weight": torch.zeros(256, 128), "vision_backbone.conv1.weight": torch.zeros(64, 3, 7, 7)},
        path,
        metadata={"name": "embedded"},
    )
    assert not is_head_checkpoint(path)
    report = describe_safetensors(path)
    assert report["tensors"] == 2 and report["values_by_module"] == {"codebook": 32768, "vision_backbone": 9408}
    assert report["metadata"] == {"name": "embedded"}


def test_info_command_prints_one_json_object(tmp_path):
    from typer.testing import CliRunner

    from uniact_adapt_cli import main, model_commands  # noqa: F401  (register the commands)
    from uniact_adapt_cli.app import app

    head, metadata = mlp_head()
    save_head(tmp_path, "h", head, metadata)
    result = CliRunner().invoke(app, ["info", str(tmp_path), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["heads"][0]["robot"] == "airbot"
