"""Square crops: the intrinsics after crop + resize are exact."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ShapeError
from pgpose.pose import cut, make_crop, mask_bbox, square_window


@pytest.mark.parametrize(("x0", "y0", "side", "size"), [(40, 25, 90, 128), (-10, 30, 200, 64), (5, 7, 64, 64)])
def test_crop_K_maps_points_exactly(x0, y0, side, size, rng) -> None:
    K = np.array([[500.0, 0.0, 301.3], [0.0, 480.0, 170.7], [0.0, 0.0, 1.0]])
    crop = make_crop(K, x0, y0, side, size)
    P = rng.uniform([-0.1, -0.1, 0.5], [0.1, 0.1, 1.0], (20, 3))
    uv = (P @ K.T)[:, :2] / P[:, 2:]
    uv_c = (P @ crop.K.T)[:, :2] / P[:, 2:]
    np.testing.assert_allclose(uv_c, (uv - [x0, y0]) * size / side, atol=1e-9)
    assert crop.bbox == (x0, y0, x0 + side, y0 + side)


def test_cut_samples_the_window_exactly() -> None:
    # an image whose value is the continuous x coordinate of each pixel centre
    h, w = 60, 80
    img = np.tile((np.arange(w) + 0.5)[None, :, None], (h, 1, 3)).astype(np.float32)
    crop = make_crop(np.eye(3), 10, 5, 20, 80)  # upscaled 4x: bilinear is exact on a ramp
    out = cut(img, crop)[..., 0]
    expect = 10 + (np.arange(80) + 0.5) * 20 / 80
    np.testing.assert_allclose(out[40, 2:-2], expect[2:-2], atol=1e-4)


def test_cut_pads_outside_and_handles_masks() -> None:
    img = np.full((10, 10, 3), 200, np.uint8)
    crop = make_crop(np.eye(3), -5, -5, 20, 20)
    out = cut(img, crop)
    assert out[0, 0].tolist() == [0, 0, 0] and out[10, 10].tolist() == [200, 200, 200]
    m = np.zeros((10, 10), bool)
    m[2:5, 3:7] = True
    mc = cut(m, make_crop(np.eye(3), 0, 0, 10, 40))
    assert mc.dtype == bool and mc.sum() == pytest.approx(12 * 16, rel=0.1)


def test_mask_bbox_and_square_window() -> None:
    m = np.zeros((50, 60), bool)
    assert mask_bbox(m) is None
    m[10:20, 30:50] = True
    assert mask_bbox(m) == (30.0, 10.0, 50.0, 20.0)
    x0, y0, side = square_window((30.0, 10.0, 50.0, 20.0), margin=0.25)
    assert side == 30 and (x0 + side / 2, y0 + side / 2) == (40.0, 15.0)
    with pytest.raises(ShapeError):
        square_window((5.0, 5.0, 5.0, 9.0))
