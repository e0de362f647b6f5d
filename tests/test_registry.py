"""One registry kind for interfaces, tasks, heads and extractors."""

from __future__ import annotations

import sys
from typing import get_args

import pytest

from uniact_adapt.errors import UniactError
from uniact_adapt.registry import Registry


def test_a_package_registry_finds_a_new_module_on_first_lookup_and_lists_in_its_declared_order(tmp_path, monkeypatch):
    """Adding a built-in is one new module; which module imports first does not decide the listing."""
    package = tmp_path / "toy_plugins"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "kinds.py").write_text(
        "from uniact_adapt.registry import Registry\nTOYS = Registry('toy', package='toy_plugins', order=lambda cls: cls.rank)\n"
    )
    # Alphabetically, `a_late` imports before `z_early`; the declared order puts z_early first.
    for module, name, rank in (("a_late", "late", 2), ("z_early", "early", 1)):
        (package / f"{module}.py").write_text(
            f"from toy_plugins.kinds import TOYS\n@TOYS.register\nclass Toy:\n    name = {name!r}\n    rank = {rank}\n"
        )
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        from toy_plugins.kinds import TOYS

        assert "toy_plugins.a_late" not in sys.modules  # nothing imported before a lookup
        assert TOYS.names() == ["early", "late"]
        assert "late" in TOYS and TOYS["late"].rank == 2
        with pytest.raises(ValueError, match="toy 'late' is registered twice"):
            TOYS.register(TOYS["late"])
    finally:
        for module in [m for m in sys.modules if m.startswith("toy_plugins")]:
            del sys.modules[module]


def test_a_registry_without_a_package_lists_in_registration_order():
    registry = Registry("thing")
    for name in ("b", "a"):
        registry.register(type(name, (), {"name": name}))
    assert registry.names() == ["b", "a"]
    assert "c" not in registry


def test_every_head_type_head_yaml_allows_has_a_registered_head_class():
    from uniact_adapt.heads.base import head_class, head_names
    from uniact_adapt.heads.checkpoint import build_head
    from uniact_adapt.heads.config import HeadConfig, HeadType

    assert head_names() == list(get_args(HeadType))
    for head_type in head_names():
        config = HeadConfig.default_for(head_type, cameras=["primary", "wrist"], primary="primary")
        assert isinstance(build_head(config, action_dim=7, proprio_dim=7), head_class(head_type))
    with pytest.raises(UniactError, match="unknown head type 'mpl'; types: mlp, act"):
        head_class("mpl")


def test_extractors_are_chosen_by_registered_name_with_each_ones_own_refusals():
    from uniact_adapt.extractors.mini import MiniExtractor
    from uniact_adapt.extractors.registry import extractor_names, load_extractor

    assert extractor_names() == ["uniact-mini", "uniact-0.5b", "uniact-mini-random"]
    assert isinstance(load_extractor("uniact-mini-random"), MiniExtractor)
    with pytest.raises(UniactError, match="unknown extractor 'uniact-maxi'; valid: uniact-mini, uniact-0.5b, uniact-mini-random"):
        load_extractor("uniact-maxi")
    with pytest.raises(UniactError, match="--extractor uniact-0.5b needs --checkpoint"):
        load_extractor("uniact-0.5b")
    with pytest.raises(UniactError, match="--checkpoint is for --extractor uniact-0.5b or uniact-mini, not uniact-mini-random"):
        load_extractor("uniact-mini-random", checkpoint="basemodel.pt")
