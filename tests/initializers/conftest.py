"""A small toy record (Gaussians on a coloured box) with 24 templates of 64 px."""

from __future__ import annotations

import pytest

from pgpose.pose.toy import write_toy_record
from pgpose.templates import TemplatesConfig


@pytest.fixture(scope="session")
def toy_record(tmp_path_factory: pytest.TempPathFactory):
    return write_toy_record(tmp_path_factory.mktemp("initializers") / "toybox", per_metre=300.0,
                            templates=TemplatesConfig(count=24, size=64))
