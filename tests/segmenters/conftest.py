"""Fixtures of the segmenter tests: a small synthetic multi-view scene."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
from synthetic_views import HALF, K, box_corners, look_at, render

from pgpose.types import Frame


@dataclass
class Scene:
    frames: list[Frame]
    images: list[np.ndarray]
    masks: list[np.ndarray]
    box3d: np.ndarray


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Scene:
    """8 posed views of a coloured box; frames have image files; the given 3D box is 25% larger."""
    root: Path = tmp_path_factory.mktemp("scene")
    rng = np.random.default_rng(0)
    frames, images, masks = [], [], []
    for i, az in enumerate(np.linspace(0, 2 * np.pi, 8, endpoint=False)):
        el = np.deg2rad(25 + 15 * (i % 2))
        centre = 0.45 * np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
        T = look_at(centre)
        img, mask = render(T, rng)
        path = root / f"{i}.png"
        cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        frames.append(Frame(index=i, image_path=path, K=K.copy(), T_cam_obj=T))
        images.append(img)
        masks.append(mask)
    return Scene(frames, images, masks, box_corners(HALF * 1.25))
