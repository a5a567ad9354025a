"""Photographic backgrounds from the images bundled with scikit-image (no download needed).

A background is a photo placed behind the full camera frame by an affine map. Crops sample the
same photo through the crop's own map, so a crop and its full frame show the same background.
Reference sequences sit on a "table": a blurred texture photo blended towards a plain table
colour that pans with the camera; test frames show a different photo each, randomly placed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from pgpose.data.synth.cameras import Crop

#: Textures used for the reference "table" backgrounds.
REFERENCE_PHOTOS = ("brick", "gravel", "grass", "coffee", "camera", "immunohistochemistry")
#: Photos used behind test frames.
TEST_PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "stereo_motorcycle", "camera", "coins",
               "hubble_deep_field", "immunohistochemistry", "moon", "brick", "gravel")


@cache
def load_photo(name: str, blur: float = 0.0) -> np.ndarray:
    """A bundled scikit-image photo as (H, W, 3) float32 sRGB in [0, 1] (grey photos become RGB).

    Args:
        name: function name in :mod:`skimage.data`, e.g. ``astronaut``.
        blur: Gaussian blur sigma in photo pixels (0 = none).
    """
    import skimage.data

    img = getattr(skimage.data, name)()
    if isinstance(img, tuple):  # stereo_motorcycle returns (left, right, disparity)
        img = img[0]
    img = np.asarray(img)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = img[..., :3].astype(np.float32) / 255.0
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    img.setflags(write=False)
    return img


@dataclass(frozen=True)
class Background:
    """A photo behind the full frame.

    Attributes:
        photo: name in :mod:`skimage.data`.
        blur: blur sigma applied to the photo.
        A: (2, 3) affine map from full-frame pixel coordinates to photo pixel coordinates
            (both pixel-edge convention).
        tint: (3,) sRGB colour the photo is blended towards.
        tint_weight: blend weight of ``tint`` (0 = the plain photo).
    """

    photo: str
    blur: float
    A: tuple[tuple[float, float, float], tuple[float, float, float]]
    tint: tuple[float, float, float]
    tint_weight: float


def _placement(rng: np.random.Generator, photo_hw: tuple[int, int], frame_wh: tuple[int, int],
               zoom: tuple[float, float], centre: np.ndarray | None = None) -> np.ndarray:
    """(2, 3) affine: rotate by a small angle, scale, and put the frame centre at ``centre``."""
    ph, pw = photo_hw
    fw, fh = frame_wh
    s = min(ph / fh, pw / fw) * rng.uniform(*zoom)
    a = np.radians(rng.uniform(-8, 8))
    R = s * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    if centre is None:
        centre = np.array([rng.uniform(0.3, 0.7) * pw, rng.uniform(0.3, 0.7) * ph])
    t = centre - R @ np.array([fw / 2, fh / 2])
    return np.concatenate([R, t[:, None]], axis=1)


@dataclass(frozen=True)
class Table:
    """The "table" of a reference sequence: one texture photo, blurred and tinted, that pans.

    Attributes:
        photo: name in :mod:`skimage.data`.
        blur: blur sigma in photo pixels.
        tint: (3,) sRGB table colour.
        tint_weight: blend weight of the table colour.
        start: (2,) photo point (fractions of its size) under the frame centre at t = 0.
        end: (2,) the same at t = 1.
    """

    photo: str
    blur: float
    tint: tuple[float, float, float]
    tint_weight: float
    start: tuple[float, float]
    end: tuple[float, float]


def random_table(rng: np.random.Generator) -> Table:
    """Draw the table of one reference sequence."""
    return Table(
        REFERENCE_PHOTOS[int(rng.integers(len(REFERENCE_PHOTOS)))],
        float(rng.uniform(1.0, 3.0)),
        tuple(float(x) for x in rng.uniform([0.45, 0.35, 0.25], [0.8, 0.7, 0.6])),
        float(rng.uniform(0.35, 0.6)),
        tuple(float(x) for x in rng.uniform(0.3, 0.7, 2)),
        tuple(float(x) for x in rng.uniform(0.3, 0.7, 2)),
    )


def reference_background(table: Table, t: float, rng: np.random.Generator, frame_wh: tuple[int, int]) -> Background:
    """The background of a reference frame at path time ``t`` in [0, 1] (the table pans with t)."""
    ph, pw = load_photo(table.photo, table.blur).shape[:2]
    start, end = np.asarray(table.start), np.asarray(table.end)
    centre = (start + (end - start) * t + rng.normal(0, 0.005, 2)) * [pw, ph]
    A = _placement(rng, (ph, pw), frame_wh, (0.6, 0.7), centre)
    return Background(table.photo, table.blur, tuple(map(tuple, A.tolist())), table.tint, table.tint_weight)


def test_background(rng: np.random.Generator, frame_wh: tuple[int, int]) -> Background:
    """A randomly chosen and placed photo behind a test frame."""
    name = TEST_PHOTOS[int(rng.integers(len(TEST_PHOTOS)))]
    ph, pw = load_photo(name).shape[:2]
    A = _placement(rng, (ph, pw), frame_wh, (0.4, 0.95))
    tint = tuple(float(x) for x in rng.uniform(0, 1, 3))
    return Background(name, 0.0, tuple(map(tuple, A.tolist())), tint, float(rng.uniform(0.0, 0.15)))


def render_background(bg: Background, width: int, height: int, crop: Crop | None = None) -> np.ndarray:
    """Sample the background for the full frame (``crop=None``) or for a crop of it.

    Returns:
        (height, width, 3) float32 sRGB in [0, 1].
    """
    photo = load_photo(bg.photo, bg.blur)
    # output array index -> output pixel-edge coordinate -> full frame -> photo -> photo array index
    out_to_full = np.eye(3)
    if crop is not None:
        out_to_full = np.array([[1 / crop.scale, 0, crop.x0], [0, 1 / crop.scale, crop.y0], [0, 0, 1]])
    half = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1]])
    M = np.linalg.inv(half) @ np.vstack([np.asarray(bg.A), [0, 0, 1]]) @ out_to_full @ half
    img = cv2.warpAffine(photo, M[:2], (width, height), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_REFLECT_101)
    return ((1 - bg.tint_weight) * img + bg.tint_weight * np.asarray(bg.tint, dtype=np.float32)).astype(np.float32)
