"""Lighting-robust, rotation-normalised appearance descriptors of masked object crops.

Used by the ``retrieval`` initialiser. An object view is normalised by its mask only, with
quantities that do not change when the image rotates: it is centred at the mask's centroid and
scaled so that a high percentile of the mask pixels' distances to the centroid (the *radius*)
maps to a fixed fraction of a small square canvas; the canvas may be rotated by an in-plane
angle. Three maps describe it:

* the soft mask on the canvas;
* the doubled-angle gradient orientation field ``(gx^2 - gy^2, 2 gx gy) / |g|`` of the masked
  grey image (background black, as in the templates) after dividing by its mean brightness:
  it ignores the gradient's polarity and the global gain, so a face that turns darker or
  brighter under other lighting still matches, and the silhouette contributes strongly;
* the masked grey image itself, made zero-mean and unit-norm inside the mask (it tells apart
  views whose silhouettes agree, e.g. a box turned by 180 degrees, while a global gain or bias
  change of the lighting cancels).

Each map is flattened and L2-normalised, so a dot product is a cosine similarity.

A template's rendered normals also give it a first-order shading model on the canvas
(:func:`shading_basis`): how much of a query's grey-level variance over the template's
silhouette some light on those normals explains (:func:`shading_similarity`) does not depend on
the light, which the grey-level map does.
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


def shading_basis(normal: np.ndarray, mask: np.ndarray, frame: MaskFrame, size: int = 48,
                  fill: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis of a first-order shading model over a view's silhouette on the canvas.

    A Lambertian surface under a distant light, away from shadows, shades as ``a + b . n`` in
    its normals ``n``; the canvas pixels inside the view's mask span that model with the columns
    ``1, nx, ny, nz``, orthonormalised (directions the normals do not vary along dropped: a
    single flat face spans the constant alone).

    Args:
        normal: (H, W, 3) float camera-frame normals of the view.
        mask: (H, W) bool silhouette.
        frame: the mask's :class:`MaskFrame`.
        size: canvas side (as :func:`describe`).
        fill: as :func:`describe`.

    Returns:
        ``(basis (size^2, 4), support (size^2,))``: orthonormal columns, zero outside the
        support (padded with zero columns where the model has fewer than 4 directions), and the
        0/1 support on the canvas.
    """
    M = canvas_affine(frame, 0.0, size, fill)
    mw = cv2.warpAffine(mask.astype(np.float32), M, (size, size), flags=cv2.INTER_LINEAR, borderValue=0.0) > 0.5
    n = np.stack([cv2.warpAffine(np.ascontiguousarray(normal[..., k], np.float32), M, (size, size),
                                 flags=cv2.INTER_LINEAR, borderValue=0.0) for k in range(3)], axis=-1)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(length > 1e-6, n / np.maximum(length, 1e-6), 0.0)  # unit again where blended with the border
    support = mw.ravel().astype(np.float32)
    X = np.concatenate((np.ones((size * size, 1), np.float32), n.reshape(-1, 3)), axis=1) * support[:, None]
    basis = np.zeros((size * size, 4), np.float32)
    if support.sum() >= 4:
        u, sv, _ = np.linalg.svd(X.astype(np.float64), full_matrices=False)
        keep = sv > 1e-6 * sv[0]
        basis[:, : int(keep.sum())] = u[:, keep]
    return basis, support


def shading_similarity(grays: np.ndarray, bases: np.ndarray, supports: np.ndarray) -> np.ndarray:
    """Share of each query canvas's grey-level variance over each template's support that the
    template's shading model explains beyond a constant (1: a light on its normals reproduces
    the query there; 0: no better than the mean).

    Args:
        grays: (A, P) query grey canvases (e.g. :func:`describe`'s grey descriptors).
        bases: (T, P, 4) :func:`shading_basis` bases.
        supports: (T, P) their supports.

    Returns:
        (A, T) float32 in [0, 1].
    """
    g = np.asarray(grays, np.float64)
    T, P, k = bases.shape
    proj = (g @ bases.transpose(1, 0, 2).reshape(P, T * k)).reshape(len(g), T, k)
    total = (proj ** 2).sum(axis=2)  # (A, T): the part in the model's span, mean included
    s = np.asarray(supports, np.float64)
    count = np.maximum(s.sum(axis=1), 1.0)
    mean_part = (g @ s.T) ** 2 / count
    var = (g * g) @ s.T - mean_part
    out = np.clip((total - mean_part) / np.maximum(var, 1e-12), 0.0, 1.0)
    return np.where(var > 1e-12, out, 0.0).astype(np.float32)


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 grey in [0, 1] of an (H, W, 3) uint8 RGB image."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0
