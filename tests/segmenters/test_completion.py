"""Convex completion of occluded masks: hull, solidity, the templates' threshold, the decision."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ShapeError
from pgpose.segmenters.completion import complete_occlusion, convex_hull_mask, solidity, solidity_threshold


def _rect(h=60, w=80, box=(10, 50, 15, 70)):
    m = np.zeros((h, w), bool)
    m[box[0]:box[1], box[2]:box[3]] = True
    return m


def test_hull_and_solidity_of_a_cut_rectangle():
    full = _rect()
    cut = full.copy()
    cut[25:50, 40:55] = False  # a notch from the bottom edge, as an occluder leaves
    assert solidity(full) == pytest.approx(1.0, abs=0.02)
    assert solidity(cut) < 0.85
    np.testing.assert_array_equal(convex_hull_mask(cut), full)
    assert solidity(np.zeros((5, 5), bool)) == 1.0 and not convex_hull_mask(np.zeros((5, 5), bool)).any()
    with pytest.raises(ShapeError):
        convex_hull_mask(np.zeros((2, 3, 4), bool))


def test_only_masks_less_solid_than_the_object_are_completed():
    views = np.stack([_rect(box=(10, 50, 15, 15 + w)) for w in (20, 40, 60)])
    thr = solidity_threshold(views, margin=0.05)
    assert 0.9 < thr < 1.0
    cut = _rect()
    cut[25:50, 40:55] = False
    np.testing.assert_array_equal(complete_occlusion(cut, thr), _rect())
    assert complete_occlusion(_rect(), thr) is None
    assert complete_occlusion(np.zeros((6, 6), bool), thr) is None
    # a non-convex object (an L shape) gets a lower threshold, so its own concavity is kept
    ell = _rect()
    ell[10:30, 40:70] = False
    assert complete_occlusion(ell, solidity_threshold(np.stack([ell] * 3))) is None
    with pytest.raises(ShapeError):
        solidity_threshold(np.zeros((0, 4, 4), bool))
