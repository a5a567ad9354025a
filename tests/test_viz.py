"""Pictures for people (:mod:`pgpose.viz`)."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.viz import colorize_signed


def test_signed_map_is_white_at_zero_red_above_blue_below_and_saturates() -> None:
    v = np.array([[0.0, 1.0, -1.0, 5.0, -5.0, 0.5]])
    rgb = colorize_signed(v, limit=1.0).astype(int)
    assert rgb[0, 0].tolist() == [255, 255, 255]
    assert rgb[0, 1, 0] > rgb[0, 1, 2] and rgb[0, 2, 2] > rgb[0, 2, 0]
    assert rgb[0, 3].tolist() == rgb[0, 1].tolist() and rgb[0, 4].tolist() == rgb[0, 2].tolist()
    assert rgb[0, 1, 1] < rgb[0, 5, 1] < 255  # half the limit: half-way to red


def test_signed_map_is_black_outside_the_mask_and_where_not_finite() -> None:
    v = np.array([[1.0, np.nan, 0.0]])
    rgb = colorize_signed(v, np.array([[True, True, False]]))
    assert rgb[0, 1].tolist() == [0, 0, 0] and rgb[0, 2].tolist() == [0, 0, 0]
    assert rgb[0, 0].any()


def test_signed_map_rejects_a_non_positive_limit() -> None:
    with pytest.raises(ValueError, match="limit"):
        colorize_signed(np.zeros((2, 2)), limit=0.0)


def test_image_grid_keeps_the_aspect_ratio() -> None:
    from pgpose.viz import image_grid

    wide = np.zeros((20, 40, 3), np.uint8)  # black, twice as wide as high
    grid = image_grid([("row", [wide, np.zeros((40, 40), np.uint8)])], tile=40, label_h=10)
    assert grid.shape == (50, 80, 3)
    cell = grid[10:, :40]
    assert (cell[:10] == 255).all() and (cell[30:] == 255).all() and (cell[10:30] == 0).all()  # letterboxed
    assert (grid[10:, 40:] == 0).all()  # a square image fills its cell


def test_write_png_is_atomic_and_returns_the_path(tmp_path) -> None:
    import cv2

    from pgpose.viz import write_png

    img = np.zeros((4, 6, 3), np.uint8)
    img[..., 0] = 200  # red in RGB
    p = write_png(tmp_path / "a" / "b.png", img)
    assert p == tmp_path / "a" / "b.png" and [q.name for q in p.parent.iterdir()] == ["b.png"]
    assert cv2.imread(str(p))[0, 0].tolist() == [0, 0, 200]  # BGR on disk


def test_put_label_wraps_and_shrinks_to_the_image() -> None:
    from pgpose.pose.overlay import put_label

    for side in (96, 256):
        img = np.full((side, side, 3), 128, np.uint8)
        put_label(img, "object not found: empty mask in the working crop")
        drawn = np.nonzero((img != 128).any(axis=2))
        assert len(drawn[0]) > 0
        assert drawn[1].max() < side - 1 and drawn[0].max() < side - 1  # wrapped and shrunk to fit
    blank = np.full((64, 64, 3), 7, np.uint8)
    assert (put_label(blank, "   ") == 7).all()
