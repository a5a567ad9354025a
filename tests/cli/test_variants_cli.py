"""``pgpose variants``: every named variant's composition and overrides readable at any width."""

from __future__ import annotations

import re

import pytest
from pgpose.cli.main import main

from pgpose import variants as _variants


def _cells(text: str) -> str:
    """The table's text with its box drawing and line breaks taken out (folded cells rejoined)."""
    return re.sub(r"[\s│┃┏┓┗┛┡┩┣┫━─┳┻╇╋┼└┘┌┐┴┬├┤]+", "", text)


@pytest.mark.parametrize("columns", ["80", "200"])
def test_variants_lists_each_composition_and_override(columns, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", columns)
    assert main(["variants"]) == 0
    out = _cells(capsys.readouterr().out)
    for name, spec in _variants.NAMED.items():
        comps = {**_variants.DEFAULTS, **spec.components}
        assert "+".join(comps[s] for s in _variants.COMPOSITE_SLOTS) in out
        for o in spec.overrides:  # folded at 80 columns, never cut with an ellipsis
            assert f"--set{o}" in out, (name, o)


def test_set_without_a_variant_is_an_error(capsys):
    assert main(["variants", "--set", "refiner.iterations=[5]"]) == 2
    assert "name it" in capsys.readouterr().err
