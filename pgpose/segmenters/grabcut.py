"""GrabCut refinement of a soft object mask (a segmenter's probability map).

A learned mask is right about where the object is but soft at its border: where the
background resembles the object, probability bleeds outwards. GrabCut fits colour models of
object and background to *this* image and cuts along colour edges, which is what a
low-texture object on a cluttered background needs. The probability map seeds the labels:

* ``prob >= fg``: certain object (``GC_FGD``); ``prob <= bg``: certain background (``GC_BGD``);
* in between, probable object / background by ``prob > 0.5``;
* a ring of ``ring`` pixels at the image border is background (query crops are cut with a
  margin around the object).

GrabCut sometimes floods a crop whose background has the object's colours; the result is
kept only when it agrees with the thresholded probability map (IoU ``>= min_agreement``),
else the thresholded map is returned.

Once a pose is estimated, :func:`grabcut_with_silhouette` segments the crop again with the
object's rendered silhouette as the prior instead of the probabilities: whatever lies farther
than a few pixels outside it is background, which removes a bleed that the probabilities
carried (the pose pipeline's mask rounds).
"""

from __future__ import annotations

import cv2
import numpy as np

from pgpose.errors import ShapeError


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of a boolean mask (the mask itself if it has <= 1).

    Shape:
        mask (H, W) -> (H, W) bool
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return mask.astype(bool)
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (0 when both are empty)."""
    union = int((a | b).sum())
    return float((a & b).sum()) / union if union else 0.0


def _run_grabcut(image: np.ndarray, labels: np.ndarray, fallback: np.ndarray, iterations: int, min_agreement: float,
                 seed: int) -> tuple[np.ndarray, bool]:
    """GrabCut from initial ``labels`` (modified in place); the largest object component, or
    ``(fallback, False)`` when GrabCut fails or its mask's IoU with ``fallback`` is below
    ``min_agreement``."""
    cv2.setRNGSeed(seed)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    try:
        cv2.grabCut(np.ascontiguousarray(image), labels, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
    except cv2.error:
        return fallback, False
    out = largest_component((labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD))
    if mask_iou(out, fallback) < min_agreement:
        return fallback, False
    return out, True


def grabcut_refine(
    image: np.ndarray,
    prob: np.ndarray,
    threshold: float = 0.7,
    fg: float = 0.95,
    bg: float = 0.3,
    ring: int = 2,
    iterations: int = 3,
    min_agreement: float = 0.5,
    seed: int = 0,
) -> tuple[np.ndarray, bool]:
    """Sharpen a probability mask with GrabCut (see the module docstring).

    Args:
        image: (H, W, 3) uint8 RGB image.
        prob: (H, W) float object probability in [0, 1].
        threshold: probability threshold of the fallback mask.
        fg: probabilities at or above this are certain object.
        bg: probabilities at or below this are certain background.
        ring: border pixels labelled background (0: none).
        iterations: GrabCut iterations.
        min_agreement: minimal IoU between the GrabCut mask and ``prob > threshold``.
        seed: OpenCV RNG seed (GrabCut's colour-model initialisation).

    Returns:
        ``(mask, refined)``: (H, W) bool mask and whether it is GrabCut's (False: the
        thresholded probabilities, because GrabCut could not run or disagreed).

    Raises:
        ShapeError: image and probability map do not match.
    """
    image = np.asarray(image)
    prob = np.asarray(prob, np.float32)
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[:2] != prob.shape:
        raise ShapeError(f"grabcut_refine: expected an (H, W, 3) image and an (H, W) probability map, "
                         f"got {image.shape} and {prob.shape}")
    base = prob > threshold
    labels = np.where(prob > 0.5, cv2.GC_PR_FGD, cv2.GC_PR_BGD).astype(np.uint8)
    labels[prob >= fg] = cv2.GC_FGD
    labels[prob <= bg] = cv2.GC_BGD
    if ring > 0:
        labels[:ring] = labels[-ring:] = cv2.GC_BGD
        labels[:, :ring] = labels[:, -ring:] = cv2.GC_BGD
    is_fg = (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)
    if not is_fg.any() or is_fg.all():
        return base, False
    return _run_grabcut(image, labels, base, iterations, min_agreement, seed)


def silhouette_band(silhouette: np.ndarray, band: int) -> np.ndarray:
    """The silhouette dilated by ``band`` pixels (a square neighbourhood). Shape: (H, W) -> (H, W) bool."""
    k = np.ones((2 * band + 1, 2 * band + 1), np.uint8)
    return cv2.dilate(np.asarray(silhouette, np.uint8), k) > 0


def grabcut_with_silhouette(image: np.ndarray, mask: np.ndarray, silhouette: np.ndarray, band: int = 4,
                            iterations: int = 3, min_agreement: float = 0.5, seed: int = 0) -> tuple[np.ndarray, bool]:
    """Re-segment a crop with the object's rendered silhouette at an estimated pose as the prior.

    Labels: farther than ``band`` pixels outside the silhouette is certain background (a mask
    that bled into the background loses the bleed); inside both the mask and the silhouette,
    eroded by ``band``, certain object; the rest of the mask near the silhouette probable
    object; everything else near the silhouette, including what only the silhouette covers,
    probable background. Colour decides where the two disagree: an edge of the object that the
    mask missed comes back when it has the object's colours, while an occluder that the mask
    left out and a silhouette at a slightly wrong pose covers stays out (seeding it as probable
    object let GrabCut take occluders in: refined ADD(S) on the default-profile ablation objects
    80.8 -> 82.5 %, the demo's unchanged).

    Args:
        image: (H, W, 3) uint8 RGB crop.
        mask: (H, W) bool current object mask.
        silhouette: (H, W) bool rendered silhouette at the estimated pose.
        band: width in pixels of the uncertain band around the silhouette.
        iterations: GrabCut iterations.
        min_agreement: keep GrabCut's mask only if its IoU with ``mask`` reaches this.
        seed: OpenCV RNG seed.

    Returns:
        ``(mask, refined)``: the new mask and whether it is GrabCut's (False: ``mask`` as given,
        because GrabCut could not run or disagreed with it).

    Raises:
        ShapeError: image, mask and silhouette do not match.
    """
    image, mask, sil = np.asarray(image), np.asarray(mask, bool), np.asarray(silhouette, bool)
    if image.ndim != 3 or image.shape[2] != 3 or mask.shape != image.shape[:2] or sil.shape != mask.shape:
        raise ShapeError(f"grabcut_with_silhouette: expected an (H, W, 3) image with (H, W) mask and silhouette, "
                         f"got {image.shape}, {mask.shape} and {sil.shape}")
    if not sil.any() or not mask.any():
        return mask, False
    near = silhouette_band(sil, band)
    core = cv2.erode((sil & mask).astype(np.uint8), np.ones((2 * band + 1, 2 * band + 1), np.uint8)) > 0
    labels = np.full(mask.shape, cv2.GC_BGD, np.uint8)
    labels[near] = cv2.GC_PR_BGD
    labels[near & mask] = cv2.GC_PR_FGD
    labels[core] = cv2.GC_FGD
    if not core.any():
        return mask, False
    return _run_grabcut(image, labels, mask, iterations, min_agreement, seed)
