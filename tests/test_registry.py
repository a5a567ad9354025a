from __future__ import annotations

from dataclasses import dataclass

import pytest

from pgpose.config import cfg_field
from pgpose.errors import ConfigError, DuplicateComponentError, UnknownComponentError
from pgpose.registry import Registry


@dataclass
class _Cfg:
    ratio: float = cfg_field(0.8, "Lowe ratio")
    steps: int = cfg_field(10, "iterations")
    name: str = cfg_field("a", "a name")
    flags: tuple[int, ...] = cfg_field((1, 2), "some numbers")


@pytest.fixture
def reg() -> Registry:
    r = Registry(builtin_modules=[], entry_point_group=None)

    @r.register("feature", "thing", config=_Cfg)
    class Thing:
        """A thing for tests."""

        def __init__(self, cfg: _Cfg):
            self.cfg = cfg

    @r.register("refiner", "plain")
    class Plain:
        pass

    return r


def test_build_with_defaults_dict_and_overrides(reg: Registry) -> None:
    assert reg.build("feature", "thing").cfg == _Cfg()
    obj = reg.build("feature", "thing", {"ratio": "0.5"}, steps="3")
    assert obj.cfg.ratio == 0.5 and obj.cfg.steps == 3
    assert reg.build("feature", "thing", _Cfg(ratio=0.1)).cfg.ratio == 0.1
    assert reg.build("feature", "thing", {"flags": "4,5"}).cfg.flags == (4, 5)


def test_entry_metadata(reg: Registry) -> None:
    e = reg.get("feature", "thing")
    assert e.source == "builtin" and e.description == "A thing for tests."
    assert reg.list("feature") == ["thing"]
    assert reg.list("feature", "th*") == ["thing"] and reg.list("feature", "x*") == []


def test_description_is_the_docstrings_first_paragraph(reg: Registry) -> None:
    @reg.register("refiner", "wrapped")
    class Wrapped:
        """A summary that goes on
        over a second line.

        Details that are not shown.
        """

    assert reg.get("refiner", "wrapped").description == "A summary that goes on over a second line."


def test_duplicate_raises(reg: Registry) -> None:
    with pytest.raises(DuplicateComponentError, match="already registered"):

        @reg.register("feature", "thing")
        class Other:
            pass


def test_unknown_name_lists_known(reg: Registry) -> None:
    with pytest.raises(UnknownComponentError, match="known features: thing"):
        reg.get("feature", "nope")


def test_unknown_kind(reg: Registry) -> None:
    with pytest.raises(UnknownComponentError, match="unknown component kind"):
        reg.register("gizmo", "x")
    reg.add_kind("gizmo", "a new kind")
    reg.register("gizmo", "x")(type("X", (), {}))
    assert reg.list("gizmo") == ["x"]


def test_bad_config_values(reg: Registry) -> None:
    with pytest.raises(ConfigError, match="unknown field"):
        reg.build("feature", "thing", {"ratoi": 1})
    with pytest.raises(ConfigError, match="expected float"):
        reg.build("feature", "thing", {"ratio": "abc"})
    with pytest.raises(Exception, match="takes no configuration"):
        reg.build("refiner", "plain", {"x": 1})


def test_source_context(reg: Registry) -> None:
    with reg.source("my-dist"):

        @reg.register("refiner", "ext")
        class Ext:
            pass

    assert reg.get("refiner", "ext").source == "my-dist"
