"""Partial occluders: random coloured polygons in front of the object.

An occluder is defined in full-frame pixel coordinates and rasterised in the full frame or in a
crop through the crop's map, so both images agree. Object masks are the object pixels the
occluder leaves visible.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pgpose.data.synth.cameras import Crop

_SHIFT = 4  # sub-pixel bits of cv2.fillPoly


@dataclass(frozen=True)
class Occluder:
    """A filled polygon with a vertical colour gradient.

    Attributes:
        points: (P, 2) polygon vertices in full-frame pixel coordinates (pixel-edge convention).
        top: (3,) sRGB colour at the polygon's top.
        bottom: (3,) sRGB colour at its bottom.
    """

    points: tuple[tuple[float, float], ...]
    top: tuple[float, float, float]
    bottom: tuple[float, float, float]


def random_occluder(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> Occluder:
    """A star-shaped polygon overlapping one side of the object's box.

    Args:
        rng: random generator.
        lo: (2,) top-left of the object's projected box in full-frame pixels.
        hi: (2,) bottom-right of it.
    """
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    ang = rng.uniform(0, 2 * np.pi)
    c = centre + half * rng.uniform(0.55, 0.95) * np.array([np.cos(ang), np.sin(ang)])
    radius = rng.uniform(0.45, 0.8) * half.max()
    n = int(rng.integers(5, 10))
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = radius * rng.uniform(0.55, 1.0, n)
    pts = c + np.stack([r * np.cos(angles), r * np.sin(angles)], axis=1)
    top = rng.uniform(0.05, 0.95, 3)
    bottom = np.clip(top * rng.uniform(0.5, 0.9), 0, 1)
    return Occluder(tuple(map(tuple, pts.tolist())), tuple(top.tolist()), tuple(bottom.tolist()))


def render_occluder(occ: Occluder, width: int, height: int, crop: Crop | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise an occluder (anti-aliased) in the full frame or in a crop.

    Returns:
        ``(alpha, color)``: (height, width) float32 coverage in [0, 1] and (height, width, 3)
        float32 sRGB colour.
    """
    pts = np.asarray(occ.points)
    if crop is not None:
        pts = crop.to_crop(pts)
    canvas = np.zeros((height, width), np.uint8)
    fixed = np.round((pts - 0.5) * (1 << _SHIFT)).astype(np.int32)  # pixel centres sit at i + 0.5
    cv2.fillPoly(canvas, [fixed], 255, lineType=cv2.LINE_AA, shift=_SHIFT)
    ys = np.arange(height, dtype=np.float32) + 0.5
    w = np.clip((ys - pts[:, 1].min()) / max(np.ptp(pts[:, 1]), 1e-6), 0, 1)[:, None]
    col = (1 - w) * np.asarray(occ.top, np.float32) + w * np.asarray(occ.bottom, np.float32)
    color = np.broadcast_to(col[:, None, :], (height, width, 3)).astype(np.float32)
    return canvas.astype(np.float32) / 255.0, color
