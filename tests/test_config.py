from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import pytest

from pgpose import config
from pgpose.config import cfg_field
from pgpose.errors import ConfigError


@dataclass
class Inner:
    k: int = cfg_field(3, "neighbours")


@dataclass
class Outer:
    lr: float = cfg_field(1e-3, "learning rate")
    use: bool = cfg_field(True, "switch")
    mode: Literal["a", "b"] = cfg_field("a", "mode")
    maybe: float | None = cfg_field(None, "optional")
    inner: Inner = cfg_field(Inner(), "nested")
    sizes: list[int] = cfg_field([1, 2], "sizes")


def test_coercion() -> None:
    c = config.from_dict(Outer, {"lr": "0.5", "use": "off", "mode": "b", "maybe": "2", "inner": {"k": "7"}, "sizes": "[3,4]"})
    assert c.lr == 0.5 and c.use is False and c.mode == "b" and c.maybe == 2.0 and c.inner.k == 7 and c.sizes == [3, 4]
    assert config.from_dict(Outer, {"maybe": "none"}).maybe is None


def test_errors() -> None:
    with pytest.raises(ConfigError, match="expected one of"):
        config.from_dict(Outer, {"mode": "c"})
    with pytest.raises(ConfigError, match="true/false"):
        config.from_dict(Outer, {"use": "maybe"})
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        config.parse_override("novalue")


def test_to_dict_and_describe() -> None:
    d = config.to_dict(Outer())
    assert d["inner"] == {"k": 3} and d["sizes"] == [1, 2]
    names = [row[0] for row in config.describe(Outer)]
    assert names == ["lr", "use", "mode", "maybe", "inner", "sizes"]
    assert all(row[3] for row in config.describe(Outer))


def test_mutable_defaults_are_fresh() -> None:
    a, b = Outer(), Outer()
    a.sizes.append(9)
    assert b.sizes == [1, 2]


def test_a_partial_nested_override_keeps_the_fields_own_default() -> None:
    """planar GS's `planes` default is FACE_PLANE_DETECTION, not PlaneDetectionConfig()."""
    from pgpose.representations.pgs import FACE_PLANE_DETECTION
    from pgpose.variants import resolve

    planes = resolve("full", ["representation.planes.seed=1"]).config("representation").planes
    assert planes.seed == 1
    assert config.to_dict(planes) == {**config.to_dict(FACE_PLANE_DETECTION), "seed": 1}


def test_integer_fields_take_whole_numbers_only() -> None:
    @dataclass
    class C:
        n: int = cfg_field(1, "count")

    assert config.from_dict(C, {"n": "1e3"}).n == 1000 and config.from_dict(C, {"n": "7"}).n == 7
    with pytest.raises(ConfigError, match="expected int"):
        config.from_dict(C, {"n": "1000.9"})


def test_a_misspelt_correspondence_source_is_a_config_error_at_resolve() -> None:
    from pgpose.variants import resolve

    with pytest.raises(ConfigError, match="unknown correspondence 'sfit'"):
        resolve("full", ["initializer.features=sfit"])
    with pytest.raises(ConfigError, match=r"unknown field\(s\) \['ratoi'\]"):
        resolve("full", ["initializer.correspondence.ratoi=0.8"])
    with pytest.raises(ConfigError, match="hypothesis_relit_weight"):
        resolve("full", ["pipeline.hypothesis_relit_weight=-1"])


def test_an_unresolvable_annotation_is_named_and_the_other_fields_still_convert(tmp_path, monkeypatch) -> None:
    """A plugin config whose module postpones annotations and imports one type under TYPE_CHECKING."""
    import importlib
    import sys

    (tmp_path / "plug_cfg.py").write_text(
        "from __future__ import annotations\n"
        "from dataclasses import dataclass\n"
        "from typing import TYPE_CHECKING\n"
        "from pgpose.config import cfg_field\n"
        "if TYPE_CHECKING:\n"
        "    from pathlib import Path\n"
        "@dataclass\n"
        "class PlugConfig:\n"
        "    flag: bool = cfg_field(True, 'a switch')\n"
        "    ratio: float = cfg_field(0.5, 'a ratio')\n"
        "    where: Path | None = cfg_field(None, 'a path')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("plug_cfg")
    try:
        cfg = config.from_dict(mod.PlugConfig, {"flag": "false", "ratio": "0.7"})
        assert cfg.flag is False and cfg.ratio == 0.7
        with pytest.raises(ConfigError, match="cannot be resolved"):
            config.from_dict(mod.PlugConfig, {"where": "/tmp"})
    finally:
        sys.modules.pop("plug_cfg", None)
