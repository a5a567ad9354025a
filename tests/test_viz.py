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
