"""SIFT / ORB / AKAZE extractors: masks, limits, coordinate convention, errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pgpose import registry
from pgpose.errors import ShapeError
from pgpose.features.base import Keypoints, from_opencv

NAMES = ["sift", "orb", "akaze"]


@pytest.mark.parametrize("name", NAMES)
def test_mask_and_dtypes(name, image, mask):
    ext = registry.build("feature", name)
    full = ext.extract(image)
    inside = ext.extract(image, mask)
    assert 0 < len(inside) < len(full)
    x, y = inside.xy.T
    assert np.all((x >= 30) & (x < 120) & (y >= 20) & (y < 90))


@pytest.mark.parametrize("name", NAMES)
def test_max_keypoints(name, image):
    ext = registry.build("feature", name, max_keypoints=10)
    kps = ext.extract(image)
    assert 0 < len(kps) <= 10
    if name != "orb":  # ORB spreads its budget over pyramid levels inside OpenCV
        ref = registry.build("feature", name, max_keypoints=10_000).extract(image)
        np.testing.assert_allclose(kps.scores, ref.scores[:10])


@pytest.mark.parametrize("name", NAMES)
def test_bad_inputs(name, image):
    ext = registry.build("feature", name)
    with pytest.raises(ShapeError, match="RGB"):
        ext.extract(image[..., 0])
    with pytest.raises(ShapeError, match="uint8"):
        ext.extract(image.astype(np.float32))
    with pytest.raises(ShapeError, match="mask"):
        ext.extract(image, np.ones((10, 10), bool))


def test_from_opencv_shifts_by_half_pixel():
    kps = from_opencv(
        [cv2.KeyPoint(10.0, 20.0, 3.0, response=2.0)], np.zeros((1, 128), np.float32), 128, False
    )
    np.testing.assert_array_equal(kps.xy, [[10.5, 20.5]])
    np.testing.assert_array_equal(kps.pixels(), [[20, 10]])


def test_sift_blob_centre_in_continuous_coordinates():
    """A blob centred on pixel (row 40, col 60) is found at (60.5, 40.5)."""
    yy, xx = np.mgrid[0:96, 0:128]
    blob = 30 + 200 * np.exp(-((yy - 40) ** 2 + (xx - 60) ** 2) / (2 * 4.0**2))
    img = np.repeat(blob[..., None], 3, axis=2).astype(np.uint8)
    kps = registry.build("feature", "sift").extract(img)
    d = np.linalg.norm(kps.xy - [60.5, 40.5], axis=1)
    assert d.min() < 0.05


def test_keypoints_validation():
    with pytest.raises(ShapeError):
        Keypoints(np.zeros((3, 2)), np.zeros((2, 8), np.float32), np.zeros(3))
    with pytest.raises(ShapeError):
        Keypoints(np.zeros((1, 2)), np.zeros((1, 8), np.float64), np.zeros(1))
    empty = Keypoints.empty(32, binary=True)
    assert len(empty) == 0 and empty.binary and empty.desc.shape == (0, 32)
