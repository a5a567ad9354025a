from __future__ import annotations

import json
from dataclasses import dataclass

import pytest

from pgpose import registry, variants
from pgpose.config import cfg_field, to_dict
from pgpose.errors import ConfigError, UnknownComponentError
from pgpose.registry import Registry
from pgpose.representations.planes import PlaneDetectionConfig


@dataclass
class ReprCfg:
    coplanarity_weight: float = cfg_field(1.0, "lambda_plane")
    iterations: int = cfg_field(100, "steps")


@dataclass
class InitCfg:
    features: str = cfg_field("learned", "correspondence source")


@pytest.fixture
def fake_registry(monkeypatch: pytest.MonkeyPatch) -> Registry:
    r = Registry(builtin_modules=[], entry_point_group=None)
    for kind, name, cfg in [
        ("representation", "pgs", ReprCfg),
        ("representation", "vanilla", ReprCfg),
        ("initializer", "pnp", InitCfg),
        ("initializer", "retrieval", None),
        ("refiner", "gs", None),
        ("refiner", "none", None),
        ("segmenter", "dataset", None),
        ("segmenter", "box-grabcut", None),
        ("rasterizer", "auto", None),
        ("pipeline", "default", None),
    ]:
        r.register(kind, name, config=cfg)(type(name, (), {"__init__": lambda self, c=None: None}))
    monkeypatch.setattr(registry, "make_config", r.make_config)
    monkeypatch.setattr(registry, "build", r.build)
    monkeypatch.setattr(registry, "has", r.has)
    return r


def test_named_rows_exist() -> None:
    assert set(variants.ABLATION_ROWS) <= set(variants.NAMED)
    for row in ["full", "no-planar", "no-coplanarity", "no-pnp", "no-refiner"]:
        assert row in variants.NAMED


def test_no_coplanarity_equals_composite_with_override(fake_registry: Registry) -> None:
    a = variants.resolve("no-coplanarity")
    b = variants.resolve("pgs+pnp+gs", ["representation.coplanarity_weight=0"])
    assert a.components == b.components and a.configs == b.configs
    assert a.configs["representation"]["coplanarity_weight"] == 0.0
    assert variants.resolve("full").configs["representation"]["coplanarity_weight"] == 1.0


def test_components_and_slot_swap(fake_registry: Registry) -> None:
    v = variants.resolve("vanilla+retrieval+none")
    assert v.components["representation"] == "vanilla" and v.components["refiner"] == "none"
    assert v.components["segmenter"] == "dataset"
    w = variants.resolve("full", ["segmenter=box-grabcut"])
    assert w.components["segmenter"] == "box-grabcut"


def test_json_round_trip(fake_registry: Registry) -> None:
    v = variants.resolve("no-pnp", ["representation.iterations=7"])
    again = variants.ResolvedVariant.from_dict(json.loads(v.to_json()))
    assert again.to_dict() == v.to_dict()
    assert v.slot_key("representation") == again.slot_key("representation")
    assert v.slot_key("representation") != variants.resolve("full").slot_key("representation")


def test_shared_representation_key(fake_registry: Registry) -> None:
    # no-pnp and no-refiner differ only online: they share the built representation
    assert variants.resolve("no-pnp").slot_key("representation") == variants.resolve("no-refiner").slot_key("representation")


def test_errors(fake_registry: Registry) -> None:
    with pytest.raises(ConfigError, match="unknown variant"):
        variants.resolve("pgs+pnp")
    with pytest.raises(UnknownComponentError, match="known representations: pgs, vanilla"):
        variants.resolve("mesh+pnp+gs")
    with pytest.raises(ConfigError, match="unknown slot"):
        variants.resolve("full", ["reprsentation.x=1"])
    with pytest.raises(ConfigError, match="unknown field"):
        variants.resolve("full", ["representation.nope=1"])


def test_require_subset(fake_registry: Registry) -> None:
    v = variants.resolve("pgs+magic+gs", require=("representation", "segmenter"))
    assert v.components["initializer"] == "magic" and v.configs["initializer"] == {}
    with pytest.raises(UnknownComponentError):
        variants.resolve("pgs+magic+gs")


def test_local_planes_variant_is_full_with_its_overrides() -> None:
    """The real registry: ``local-planes`` changes only planar GS's plane settings, to the paper's."""
    full, local = variants.resolve("full"), variants.resolve("local-planes")
    assert local.components == full.components
    rep, rep_full = local.configs["representation"], full.configs["representation"]
    assert rep["planes"]["offset_quantile"] is None and rep_full["planes"]["offset_quantile"] == 0.05
    assert rep["planes"] == to_dict(PlaneDetectionConfig())  # the detector's own (the paper's) defaults
    assert rep["coplanarity_weight"] == 0.05 and rep["assign_distance"] == 0.02
    assert rep_full["coplanarity_weight"] == 1.0 and rep_full["assign_distance"] == 0.06
    changed = {k for k in rep if rep[k] != rep_full[k]}
    assert changed == {"planes", "coplanarity_weight", "assign_distance"}
    assert {k: v for k, v in local.configs.items() if k != "representation"} == \
        {k: v for k, v in full.configs.items() if k != "representation"}
