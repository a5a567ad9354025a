"""GrabCut refinement of a soft mask: sharper where colours separate, safe where they do not."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pgpose.errors import ShapeError
from pgpose.segmenters.grabcut import grabcut_refine, grabcut_with_silhouette, largest_component, mask_iou


def _scene(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A flat grey object (a rotated rectangle) on a noisy, colourful background."""
    rng = np.random.default_rng(seed)
    img = (rng.random((96, 96, 3)) * 120 + np.array([120, 40, 20])).clip(0, 255).astype(np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 1.5)
    true = np.zeros((96, 96), np.uint8)
    cv2.fillPoly(true, [np.array([[30, 20], [70, 28], [62, 78], [24, 70]], np.int32)], 1)
    img[true > 0] = (150, 150, 155)
    return img, true.astype(bool)


def test_grabcut_sharpens_a_bleeding_probability_map() -> None:
    img, true = _scene()
    # a blurred, dilated probability map: the object's border bleeds by ~6 px
    prob = cv2.GaussianBlur(cv2.dilate(true.astype(np.float32), np.ones((9, 9))), (0, 0), 4.0)
    prob = np.clip(prob * 1.2, 0, 1)
    mask, refined = grabcut_refine(img, prob, threshold=0.5)
    assert refined
    assert mask_iou(mask, true) > 0.85 > mask_iou(prob > 0.5, true) + 0.1


def test_grabcut_disagreeing_with_the_network_keeps_the_thresholded_map() -> None:
    img, true = _scene()
    prob = np.where(true, 0.9, 0.1).astype(np.float32)
    # an image without the object: GrabCut cannot find the shape the probabilities describe
    blank = np.full_like(img, 128)
    mask, refined = grabcut_refine(blank, prob, threshold=0.5, bg=0.0, fg=1.0, min_agreement=0.9)
    assert not refined
    np.testing.assert_array_equal(mask, prob > 0.5)


def test_grabcut_without_foreground_or_bad_shapes() -> None:
    img, _ = _scene()
    mask, refined = grabcut_refine(img, np.zeros((96, 96), np.float32))
    assert not refined and not mask.any()
    with pytest.raises(ShapeError, match="probability map"):
        grabcut_refine(img, np.zeros((50, 50), np.float32))


def test_largest_component_and_iou() -> None:
    m = np.zeros((10, 10), bool)
    m[1:3, 1:3] = True
    m[5:9, 5:9] = True
    big = largest_component(m)
    assert big.sum() == 16 and not big[1, 1]
    assert mask_iou(big, m) == pytest.approx(16 / 20)
    assert mask_iou(np.zeros_like(m), np.zeros_like(m)) == 0.0


def test_silhouette_prior_cuts_a_bleed_far_from_the_render() -> None:
    img, true = _scene()
    bled = true.copy()
    bled[60:90, 55:90] = True  # the mask ran into the background far from the object
    bled = largest_component(bled)
    new, refined = grabcut_with_silhouette(img, bled, true, band=3)
    assert refined
    assert mask_iou(new, true) > 0.9 > mask_iou(bled, true) + 0.1


def test_silhouette_prior_keeps_an_occluder_out() -> None:
    img, true = _scene()
    occ = np.zeros_like(true)
    occ[40:60, 20:45] = True
    img[occ] = (30, 200, 40)  # a green occluder over part of the object
    visible = true & ~occ
    new, refined = grabcut_with_silhouette(img, visible, true, band=3)
    assert refined
    assert mask_iou(new, visible) > 0.9 and not (new & occ).sum() > 0.1 * occ.sum()


def test_silhouette_prior_does_not_claim_what_only_the_render_covers() -> None:
    img, true = _scene()
    # an occluder coloured like the background lies across the object's top edge: the mask
    # leaves it out, the render at a slightly wrong pose covers it
    occ = np.zeros_like(true)
    occ[16:30, 28:72] = True
    img[occ] = cv2.GaussianBlur(img, (0, 0), 6.0)[occ]
    visible = true & ~occ
    new, refined = grabcut_with_silhouette(img, visible, true | occ, band=3)
    assert refined and (new & occ).sum() < 0.1 * (occ & ~visible).sum()
    # a strip of the object that the mask missed comes back: its colour is the object's
    missed = true.copy()
    missed[:, 60:] = False
    img2, _ = _scene()
    new, refined = grabcut_with_silhouette(img2, missed, true, band=3)
    assert refined and mask_iou(new, true) > 0.9 > mask_iou(missed, true)


def test_silhouette_prior_edge_cases() -> None:
    img, true = _scene()
    empty = np.zeros_like(true)
    mask, refined = grabcut_with_silhouette(img, true, empty)
    assert not refined and np.array_equal(mask, true)
    with pytest.raises(ShapeError, match="silhouette"):
        grabcut_with_silhouette(img, true, empty[:10])
