"""Pinhole camera helpers and the project's pixel-centre convention.

Pixel convention of the whole project (rasterizer, back-projection, the synthetic data, keypoints,
``Camera.scaled/cropped``): the centre of the pixel in row ``i`` and column ``j`` has continuous
image coordinates ``(u, v) = (j + 0.5, i + 0.5)``; pixel ``(0, 0)`` covers ``[0, 1)^2``. With this
convention resizing an image by ``s`` scales K by ``s`` exactly, and cropping at ``(x0, y0)``
subtracts ``(x0, y0)`` from the principal point. OpenCV keypoints (integer centres) are shifted by
+0.5 where they enter pgpose (:mod:`pgpose.features`); PnP is convention-agnostic as long as the
2D points and K agree.
"""

from __future__ import annotations

import numpy as np
import torch

from pgpose.errors import ShapeError

#: Image coordinate of the centre of pixel 0 (continuous convention, as gsplat and 3DGS use).
PIXEL_CENTER = 0.5


def _check_K(K: torch.Tensor, name: str) -> None:
    if K.shape != (3, 3):
        raise ShapeError(f"{name}: expected intrinsics K of shape (3, 3), got {tuple(K.shape)}")


def pixel_grid(height: int, width: int, *, dtype: torch.dtype = torch.float32, device=None) -> torch.Tensor:
    """Image coordinates ``(u, v)`` of every pixel centre.

    Returns:
        ``grid[i, j] = (j + PIXEL_CENTER, i + PIXEL_CENTER)``.

    Shape:
        -> (H, W, 2)
    """
    v, u = torch.meshgrid(
        torch.arange(height, dtype=dtype, device=device), torch.arange(width, dtype=dtype, device=device), indexing="ij"
    )
    return torch.stack((u, v), dim=-1) + PIXEL_CENTER


def pixel_rays(K: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Camera-frame rays ``K^-1 [u, v, 1]^T`` through every pixel centre (z component = 1).

    Shape:
        K (3, 3) -> (H, W, 3)
    """
    _check_K(K, "pixel_rays")
    uv = pixel_grid(height, width, dtype=K.dtype, device=K.device)
    uv1 = torch.cat((uv, torch.ones_like(uv[..., :1])), dim=-1)
    return uv1 @ torch.linalg.inv(K).transpose(0, 1)


def project_points(points_cam: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Pixel coordinates of camera-frame points (no culling; z must be non-zero).

    Shape:
        points_cam (N, 3), K (3, 3) -> (N, 2)
    """
    _check_K(K, "project_points")
    if points_cam.shape[-1] != 3:
        raise ShapeError(f"project_points: expected points of shape (N, 3), got {tuple(points_cam.shape)}")
    p = points_cam @ K.transpose(0, 1)
    return p[..., :2] / p[..., 2:3]


def backproject_depth(depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Camera-frame 3D points of a depth map (z-depth): ``P = z K^-1 [u, v, 1]^T``.

    Args:
        depth: z-depth per pixel (0 where invalid; those points land at the origin).
        K: intrinsics.

    Returns:
        One 3D point per pixel.

    Shape:
        depth (H, W), K (3, 3) -> (H, W, 3)
    """
    if depth.dim() != 2:
        raise ShapeError(f"backproject_depth: expected a depth map of shape (H, W), got {tuple(depth.shape)}")
    return pixel_rays(K, depth.shape[0], depth.shape[1]) * depth[..., None]


def image_zoom(K: np.ndarray, size: tuple[int, int]) -> float:
    """Mean focal length of ``K`` per pixel of the longer side of an image of ``size`` ``(w, h)``:
    how large a given object at a given distance appears in it, as a share of the image (the same
    for an image and its resized copy with K scaled alike).

    Shape:
        K (3, 3) -> float
    """
    K = np.asarray(K, np.float64)
    return float((K[0, 0] + K[1, 1]) / 2.0 / max(size))
