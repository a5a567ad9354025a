"""Completing a visible object mask where an occluder cut into it (convex completion).

An occluder in front of the object removes part of its silhouette from the visible mask, and
silhouette-based pose terms then move the object off the occluder. For objects whose silhouette
is close to convex from every side (boxes, bottles, wedges), an occluder that cuts into the
silhouette leaves a concavity the object itself never has: the mask's *solidity* (area / area
of its convex hull) drops below what the object shows from any viewpoint. Where it does, the
convex hull of the visible mask is the better estimate of the whole (amodal) silhouette.

The object's own solidity range comes from its templates (rendered over the sphere at build
time), so a non-convex object (a mug's handle) gets a lower threshold and is completed only
when its mask is clearly less solid than any of its views.
"""

from __future__ import annotations

import cv2
import numpy as np

from pgpose.errors import ShapeError


def convex_hull_mask(mask: np.ndarray) -> np.ndarray:
    """The filled convex hull of every foreground pixel of ``mask``.

    Shape:
        mask (H, W) bool -> (H, W) bool (all False for an empty mask)
    """
    m = np.asarray(mask, bool)
    if m.ndim != 2:
        raise ShapeError(f"convex_hull_mask: expected an (H, W) mask, got shape {m.shape}")
    contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = np.zeros(m.shape, np.uint8)
    if contours:
        cv2.fillPoly(out, [cv2.convexHull(np.vstack(contours))], 1)
    return (out > 0) | m


def solidity(mask: np.ndarray) -> float:
    """Area of ``mask`` over the area of its convex hull, in [0, 1] (1 for an empty mask)."""
    m = np.asarray(mask, bool)
    hull = int(convex_hull_mask(m).sum())
    return 1.0 if hull == 0 else float(m.sum()) / hull


def solidity_threshold(silhouettes: np.ndarray, margin: float = 0.05, percentile: float = 5.0) -> float:
    """Solidity below which a mask of this object counts as cut by an occluder.

    Args:
        silhouettes: (V, H, W) bool silhouettes of the object from many viewpoints (templates).
        margin: how far below the object's own low solidity a mask must fall.
        percentile: the object's "low" solidity, a percentile over the views.

    Returns:
        ``percentile(solidities) - margin``.
    """
    s = np.asarray(silhouettes, bool)
    if s.ndim != 3 or len(s) == 0:
        raise ShapeError(f"solidity_threshold: expected (V, H, W) silhouettes with V > 0, got shape {s.shape}")
    values = [solidity(v) for v in s if v.any()]
    return float(np.percentile(values, percentile)) - float(margin) if values else 0.0


def complete_occlusion(mask: np.ndarray, threshold: float) -> np.ndarray | None:
    """The convex completion of ``mask`` when its solidity is below ``threshold``, else None.

    Shape:
        mask (H, W) bool -> (H, W) bool or None
    """
    m = np.asarray(mask, bool)
    if not m.any() or solidity(m) >= threshold:
        return None
    return convex_hull_mask(m)
