"""Contract tests every registered component gets for free (parametrised over the registry)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from pgpose import config as _config
from pgpose import registry
from pgpose.errors import PgposeError

ENTRIES = [(e.kind, e.name) for e in registry.entries()]


@pytest.mark.parametrize("kind,name", ENTRIES, ids=[f"{k}:{n}" for k, n in ENTRIES])
def test_entry_is_documented(kind: str, name: str) -> None:
    e = registry.get(kind, name)
    assert e.description, f"{kind} {name!r} needs a docstring (its first paragraph is shown by `pgpose plugins`)"
    assert e.source == "builtin" or e.source


@pytest.mark.parametrize("kind,name", ENTRIES, ids=[f"{k}:{n}" for k, n in ENTRIES])
def test_config_fields_have_defaults_and_help(kind: str, name: str) -> None:
    e = registry.get(kind, name)
    if e.config is None:
        return
    cfg = e.default_config()
    for fname, _type, _default, help_ in _config.describe(e.config):
        assert help_, f"{kind} {name!r}: field {fname!r} has no help string"
    # a config survives a JSON round trip (variants are written next to every result)
    data = json.loads(json.dumps(_config.to_dict(cfg)))
    assert dataclasses.asdict(_config.from_dict(e.config, data)) == dataclasses.asdict(cfg)


@pytest.mark.parametrize("kind,name", [(k, n) for k, n in ENTRIES if k != "metric"],
                         ids=[f"{k}:{n}" for k, n in ENTRIES if k != "metric"])
def test_builds_with_defaults_or_explains_why_not(kind: str, name: str) -> None:
    try:
        obj = registry.build(kind, name)
    except PgposeError as e:  # e.g. superpoint without a local weights file
        assert str(e), f"{kind} {name!r} raised an empty error"
        return
    assert obj is not None
