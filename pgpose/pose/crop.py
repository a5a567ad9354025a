"""Square crops around the object, resized to the working size, with their exact intrinsics.

Cropping the integer pixel window ``[x0, x0 + side) x [y0, y0 + side)`` (zero-padded where it
leaves the image) and resizing it to ``size`` with OpenCV (pixel-edge aligned) maps continuous
coordinates by ``p' = (p - (x0, y0)) * size / side``; the crop's intrinsics are therefore
``Camera(K).cropped(x0, y0, side, side).scaled(size / side)``, exactly. A pose in the crop's
camera is the same pose in the original image's camera (only K changes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pgpose.errors import ShapeError
from pgpose.types import Camera


@dataclass
class Crop:
    """A square window of an image and the camera of its resized copy.

    Attributes:
        x0: left column of the window in the original image (may be negative).
        y0: top row of the window (may be negative).
        side: window side in original pixels.
        size: side of the resized crop.
        K: (3, 3) intrinsics of the resized crop.
    """

    x0: int
    y0: int
    side: int
    size: int
    K: np.ndarray

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """The window ``(x0, y0, x1, y1)`` in original continuous pixel coordinates."""
        return (float(self.x0), float(self.y0), float(self.x0 + self.side), float(self.y0 + self.side))


def mask_bbox(mask: np.ndarray) -> tuple[float, float, float, float] | None:
    """``(x0, y0, x1, y1)`` pixel-edge bounds of the True pixels of an (H, W) mask, or None if empty."""
    mask = np.asarray(mask, bool)
    if mask.ndim != 2:
        raise ShapeError(f"mask_bbox: expected an (H, W) mask, got shape {mask.shape}")
    rows = np.nonzero(mask.any(axis=1))[0]
    cols = np.nonzero(mask.any(axis=0))[0]
    if rows.size == 0:
        return None
    return float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)


def square_window(bbox: tuple[float, float, float, float], margin: float = 0.15, min_side: int = 8) -> tuple[int, int, int]:
    """Integer square window ``(x0, y0, side)`` centred on ``bbox``, enlarged by ``margin``.

    Args:
        bbox: ``(x0, y0, x1, y1)`` in continuous pixel coordinates.
        margin: added on each side, as a fraction of the box's longer side.
        min_side: smallest window side.
    """
    x0, y0, x1, y1 = (float(v) for v in bbox)
    if not (x1 > x0 and y1 > y0):
        raise ShapeError(f"square_window: empty box {bbox}")
    side = max(min_side, math.ceil(max(x1 - x0, y1 - y0) * (1.0 + 2.0 * margin)))
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    return int(math.floor(cx - side / 2.0 + 0.5)), int(math.floor(cy - side / 2.0 + 0.5)), int(side)


def make_crop(K: np.ndarray, x0: int, y0: int, side: int, size: int) -> Crop:
    """The :class:`Crop` of window ``(x0, y0, side)`` resized to ``size`` (K of the image)."""
    cam = Camera(K, max(x0 + side, 1), max(y0 + side, 1)).cropped(x0, y0, side, side).scaled(size / side)
    return Crop(int(x0), int(y0), int(side), int(size), cam.K)


def cut(image: np.ndarray, crop: Crop, interpolation: int | None = None) -> np.ndarray:
    """The window of ``crop`` cut from ``image`` (zero-padded) and resized to ``crop.size``.

    Args:
        image: (H, W, C) or (H, W) array.
        crop: the window.
        interpolation: OpenCV flag; default area averaging when shrinking, bilinear otherwise.

    Returns:
        (size, size, C) or (size, size) array of the input's dtype.
    """
    h, w = image.shape[:2]
    x0, y0, s = crop.x0, crop.y0, crop.side
    win = np.zeros((s, s) + image.shape[2:], dtype=image.dtype)
    ax0, ay0, ax1, ay1 = max(x0, 0), max(y0, 0), min(x0 + s, w), min(y0 + s, h)
    if ax1 > ax0 and ay1 > ay0:
        win[ay0 - y0:ay1 - y0, ax0 - x0:ax1 - x0] = image[ay0:ay1, ax0:ax1]
    if s == crop.size:
        return win
    if interpolation is None:
        interpolation = cv2.INTER_AREA if s > crop.size else cv2.INTER_LINEAR
    src = win.astype(np.uint8) * 255 if win.dtype == bool else win
    out = cv2.resize(src, (crop.size, crop.size), interpolation=interpolation)
    return out > 127 if win.dtype == bool else out
