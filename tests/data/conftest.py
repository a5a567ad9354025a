"""Fixtures of the data tests: a tiny hand-written OnePose-layout object (no renderer needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pgpose.data.writer import write_frame, write_intrinsics, write_object_files, write_object_meta


def _pose(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [0.01, -0.02, 0.5]
    return T


def make_tiny_object(root: Path, frames: int = 3, symmetric: bool = True, diameter: float | None = 0.2) -> Path:
    """Write ``0007-cube-toy`` with sequences ``cube-1`` and ``cube-2`` of ``frames`` 16x16 frames."""
    obj = root / "0007-cube-toy"
    box = np.array([[x, y, z] for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05)])
    write_object_files(obj, box, diameter)
    write_object_meta(obj, symmetric)
    rng = np.random.default_rng(0)
    for s in (1, 2):
        seq = obj / f"cube-{s}"
        write_intrinsics(seq, np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]))
        for i in range(frames):
            K = np.array([[40.0 + i, 0, 8.5], [0, 40.0 + i, 7.5], [0, 0, 1]])
            img = rng.integers(0, 255, (16, 16, 3), dtype=np.uint8)
            mask = np.zeros((16, 16), bool)
            mask[4:12, 5:11] = True
            write_frame(seq, i, img, K, _pose(0.1 * i), rng.uniform(0, 16, (8, 2)), mask, img.repeat(2, 0).repeat(2, 1))
    return obj


@pytest.fixture
def tiny_object(tmp_path: Path) -> Path:
    return make_tiny_object(tmp_path)


@pytest.fixture
def tiny_object_factory():
    """``make_tiny_object`` itself, for tests that need other parameters."""
    return make_tiny_object
