"""A tiny synthetic object shared by the build tests."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def tiny_object(tmp_path_factory) -> Path:
    from pgpose.data.synth import generate

    root = tmp_path_factory.mktemp("tinydata")
    return generate(root, 1, seed=3, frames_ref=10, frames_test=2, size=64, shapes=["box"], progress=False, workers=1)[0]
