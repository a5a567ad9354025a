from __future__ import annotations

import numpy as np
import pytest
import torch

from pgpose.representations.views import make_view, resize_view, resize_views


@pytest.fixture
def frame(rng):
    img = (rng.uniform(0, 255, (60, 80, 3))).astype(np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[10:50, 20:70] = True
    K = np.array([[90.0, 0, 40.0], [0, 90.0, 30.0], [0, 0, 1]])
    T = np.eye(4)
    T[2, 3] = 1.0
    return img, mask, K, T


def test_resize_view_matches_make_view_at_that_size(frame):
    img, mask, K, T = frame
    big = make_view(img, mask, K, T, 80, index=7)
    direct = make_view(img, mask, K, T, 40)
    small = resize_view(big, 40)
    assert (small.width, small.height) == (direct.width, direct.height) == (40, 30)
    torch.testing.assert_close(small.K, direct.K)
    assert small.index == 7 and torch.equal(small.T_cam_obj, big.T_cam_obj)
    assert set(torch.unique(small.mask).tolist()) <= {0.0, 1.0}
    assert (small.mask != direct.mask).float().mean() < 0.05
    assert (small.image - direct.image).abs().mean() < 0.05


def test_resize_view_is_the_identity_at_its_own_size(frame):
    v = make_view(*frame, 80)
    assert resize_view(v, 80) is v
    assert [w.width for w in resize_views([v, v], 20)] == [20, 20]
