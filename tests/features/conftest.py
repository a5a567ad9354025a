"""Shared fixtures: a textured test image and random SuperPoint weights."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from pgpose.features.superpoint import SuperPointNet


def textured_image(h: int = 120, w: int = 160, seed: int = 0) -> np.ndarray:
    """(h, w, 3) uint8 RGB image with blob-like texture and a few polygons (many corners)."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.integers(0, 256, (h, w, 3), dtype=np.uint8), (0, 0), 1.5)
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)
    for _ in range(6):
        pts = rng.integers(0, [w, h], size=(3, 2)).astype(np.int32)
        cv2.fillConvexPoly(img, pts, tuple(int(c) for c in rng.integers(0, 256, 3)))
    return img


@pytest.fixture(scope="session")
def image() -> np.ndarray:
    return textured_image()


@pytest.fixture(scope="session")
def mask() -> np.ndarray:
    m = np.zeros((120, 160), dtype=bool)
    m[20:90, 30:120] = True
    return m


@pytest.fixture(scope="session")
def superpoint_weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A .pth state_dict of a randomly initialised SuperPoint (plumbing tests only)."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("sp") / "superpoint_random.pth"
    torch.save(SuperPointNet().state_dict(), path)
    return path
