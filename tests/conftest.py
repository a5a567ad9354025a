"""Shared pytest fixtures."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

# Keep the suite predictable on small CI machines.
os.environ.setdefault("OMP_NUM_THREADS", "2")
os.environ.setdefault("NUMBA_NUM_THREADS", "2")


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded NumPy generator."""
    return np.random.default_rng(0)


#: Build settings that make a build take seconds (tests check plumbing, not quality).
TINY_BUILD = [
    "representation.iterations=24",
    "representation.planar_iterations=8",
    "representation.train_size=40",
    "representation.planar_train_size=48",
    "representation.init_points=400",
    "representation.checkpoint_every=8",
    "representation.fuse_views=6",
    "points.render_size=40",
    "points.max_views=6",
    "templates.count=6",
    "templates.size=32",
    "corrnet.size=32",
    "corrnet.width=4",
    "corrnet.bank_views=4",
    "corrnet.pool_size=4",
    "corrnet.iterations=2",
    "corrnet.batch_size=2",
    "corrnet.val_views=2",
]


@pytest.fixture(scope="session")
def tiny_object(tmp_path_factory) -> Path:
    """A one-object synthetic dataset (a box; 10 reference and 2 test frames at 64 px)."""
    from pgpose.data.synth import generate

    root = tmp_path_factory.mktemp("tinydata")
    return generate(root, 1, seed=3, frames_ref=10, frames_test=2, size=64, shapes=["box"], progress=False, workers=1)[0]


@pytest.fixture(scope="session")
def tiny_overrides() -> Callable[..., list[str]]:
    """``f(variant="full")``: :data:`TINY_BUILD` minus fields the variant's representation or the stages lack."""

    def overrides(variant: str = "full") -> list[str]:
        from pgpose.build import apply_profile, stages

        fields = apply_profile(variant, "quick")[0].configs["representation"]
        keep = []
        for o in TINY_BUILD:
            head, rest = o.split("=")[0].split(".", 1)
            if (head == "representation" and rest in fields) or head in stages():
                keep.append(o)
        return keep

    return overrides
