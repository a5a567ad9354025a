"""Projection of object-frame points and convex polygons into image masks.

Pixel convention: projected coordinates ``u = K [x/z, y/z, 1]`` are continuous, pixel
``(i, j)`` covering ``[j, j+1) x [i, i+1)`` (centre ``(j + 0.5, i + 0.5)``); the pixel holding
``(u, v)`` is ``(floor(v), floor(u))``. OpenCV's polygon filling uses pixel centres at integer
coordinates, so polygons are shifted by -0.5 before filling.
"""

from __future__ import annotations

import cv2
import numpy as np

from pgpose.errors import ShapeError

#: Fractional bits used for sub-pixel polygon vertices in ``cv2.fillConvexPoly``.
_SHIFT = 4


def project_points(points: np.ndarray, K: np.ndarray, T_cam_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project object-frame points into the image.

    Args:
        points: (N, 3) points in the object frame, metres.
        K: (3, 3) intrinsics.
        T_cam_obj: (4, 4) object-to-camera pose.

    Returns:
        ``(uv, z)``: (N, 2) float64 continuous pixel coordinates and (N,) camera depths. Points
        with ``z <= 0`` get non-finite ``uv``.

    Raises:
        ShapeError: ``points`` is not (N, 3).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ShapeError(f"project_points: expected (N, 3) points, got shape {points.shape}")
    cam = points @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = cam[:, :2] / np.where(z > 0, z, np.nan)[:, None]
    uv = xy @ K[:2, :2].T + K[:2, 2]
    return uv, z


def convex_mask(uv: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Fill the convex hull of 2-D points (continuous coordinates) into an (H, W) bool mask.

    Args:
        uv: (N, 2) finite points, N >= 1.
        size: (H, W) of the mask.

    Returns:
        (H, W) bool mask, True on pixels whose centre is inside the hull.
    """
    mask = np.zeros(size, dtype=np.uint8)
    pts = np.round((np.asarray(uv, dtype=np.float64) - 0.5) * (1 << _SHIFT)).astype(np.int32)
    hull = cv2.convexHull(pts.reshape(-1, 1, 2))
    cv2.fillConvexPoly(mask, hull, 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return mask.astype(bool)


def scaled_about_centroid(uv: np.ndarray, scale: float) -> np.ndarray:
    """(N, 2) points scaled by ``scale`` about the centroid of their convex hull's vertices."""
    hull = cv2.convexHull(np.asarray(uv, dtype=np.float32).reshape(-1, 1, 2)).reshape(-1, 2)
    centre = hull.astype(np.float64).mean(axis=0)
    return centre + scale * (np.asarray(uv, dtype=np.float64) - centre)
