"""Lighting-robust, rotation-normalised appearance descriptors of masked object crops.

Used by the ``retrieval`` initialiser. An object view is normalised by its mask only, with
quantities that do not change when the image rotates: it is centred at the mask's centroid and
scaled so that a high percentile of the mask pixels' distances to the centroid (the *radius*)
maps to a fixed fraction of a small square canvas; the canvas may be rotated by an in-plane
angle. Two maps describe it:

* the soft mask on the canvas;
* the doubled-angle gradient orientation field ``(gx^2 - gy^2, 2 gx gy) / |g|`` of the masked
  grey image (background black, as in the templates) after dividing by its mean brightness:
  it ignores the gradient's polarity and the global gain, so a face that turns darker or
  brighter under other lighting still matches, and the silhouette contributes strongly.

* the masked grey image itself, made zero-mean and unit-norm inside the mask (it tells apart
  views whose silhouettes agree, e.g. a box turned by 180 degrees, while a global gain or bias
  change of the lighting cancels).

Each map is flattened and L2-normalised, so a dot product is a cosine similarity.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pgpose.errors import ShapeError


@dataclass
class MaskFrame:
    """Where a mask lies in its image (continuous pixel coordinates).

    Attributes:
        centroid: (2,) mean of the mask pixels' centres ``(x, y)``.
        radius: percentile distance of the mask pixels from the centroid, in pixels.
        area: number of mask pixels.
    """

    centroid: np.ndarray
    radius: float
    area: int


def mask_frame(mask: np.ndarray, percentile: float = 98.0) -> MaskFrame:
    """Centroid, radius and area of a non-empty (H, W) bool mask.

    Raises:
        ShapeError: the mask is not 2-D or is empty.
    """
    mask = np.asarray(mask, bool)
    if mask.ndim != 2 or not mask.any():
        raise ShapeError(f"mask_frame: expected a non-empty (H, W) mask, got shape {mask.shape}, {int(mask.sum())} pixels")
    rows, cols = np.nonzero(mask)
    xy = np.stack((cols + 0.5, rows + 0.5), axis=1)
    c = xy.mean(axis=0)
    r = float(np.percentile(np.linalg.norm(xy - c, axis=1), percentile))
    return MaskFrame(c, max(r, 0.5), int(mask.sum()))


def rot2(angle: float) -> np.ndarray:
    """(2, 2) rotation of image coordinates ``(x, y)`` by ``angle`` radians (x towards y)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def canvas_affine(frame: MaskFrame, angle: float, size: int, fill: float) -> np.ndarray:
    """(2, 3) OpenCV affine matrix from an image to the normalised canvas.

    In continuous coordinates ``p' = size/2 + k R(angle) (p - centroid)`` with
    ``k = fill * size / (2 radius)``; OpenCV's matrices act on pixel-centre coordinates
    (continuous - 0.5), which the offset accounts for.
    """
    k = fill * size / (2.0 * frame.radius)
    A = k * rot2(angle)
    b = size / 2.0 + A @ (0.5 - frame.centroid) - 0.5
    return np.concatenate((A, b[:, None]), axis=1)


def describe(gray: np.ndarray, mask: np.ndarray, frame: MaskFrame, angles: np.ndarray, size: int = 48,
             fill: float = 0.9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised edge and mask descriptors of one masked view at several in-plane angles.

    Args:
        gray: (H, W) float32 grey image in [0, 1].
        mask: (H, W) bool object mask.
        frame: the mask's :class:`MaskFrame`.
        angles: (A,) in-plane angles in radians applied to the view.
        size: canvas side in pixels.
        fill: fraction of the half side the radius maps to.

    Returns:
        ``(edges, masks, grays)``: (A, 2 size^2), (A, size^2) and (A, size^2) float32 rows of
        unit L2 norm.
    """
    m = mask.astype(np.float32)
    g = gray.astype(np.float32) * m
    mean = float(g.sum() / max(m.sum(), 1.0))
    g = g / max(mean, 1e-3)
    k = fill * size / (2.0 * frame.radius)
    if k < 0.8:  # anti-alias before shrinking
        sigma = 0.4 / k
        g = cv2.GaussianBlur(g, (0, 0), sigma)
        m = cv2.GaussianBlur(m, (0, 0), sigma)
    edges, masks, grays = [], [], []
    for a in np.asarray(angles, dtype=np.float64).reshape(-1):
        M = canvas_affine(frame, float(a), size, fill)
        gw = cv2.warpAffine(g, M, (size, size), flags=cv2.INTER_LINEAR, borderValue=0.0)
        mw = cv2.warpAffine(m, M, (size, size), flags=cv2.INTER_LINEAR, borderValue=0.0)
        gx = cv2.Sobel(gw, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(gw, cv2.CV_32F, 0, 1, ksize=3)
        mag = np.sqrt(gx * gx + gy * gy) + 1e-6
        e = np.stack(((gx * gx - gy * gy) / mag, 2.0 * gx * gy / mag))
        e = np.stack([cv2.GaussianBlur(c, (0, 0), 1.0) for c in e]).ravel()
        edges.append(e / max(np.linalg.norm(e), 1e-9))
        mv = cv2.GaussianBlur(mw, (0, 0), 1.0).ravel()
        masks.append(mv / max(np.linalg.norm(mv), 1e-9))
        inside = mw > 0.5
        gv = np.where(inside, gw - (gw[inside].mean() if inside.any() else 0.0), 0.0).ravel()
        grays.append(gv / max(np.linalg.norm(gv), 1e-9))
    return np.asarray(edges, np.float32), np.asarray(masks, np.float32), np.asarray(grays, np.float32)


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 grey in [0, 1] of an (H, W, 3) uint8 RGB image."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0
