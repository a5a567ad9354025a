"""Initial points for Gaussian training: the surface of the visual hull carved in the 3D box."""

from __future__ import annotations

from collections.abc import Sequence as Seq

import numpy as np
from scipy import ndimage

from pgpose.errors import DataError
from pgpose.representations.pointcloud import project
from pgpose.representations.views import TrainView


def carve_hull(box3d: np.ndarray, views: Seq[TrainView], resolution: int = 64, vote: float = 0.9, margin: float = 0.05) -> tuple[np.ndarray, np.ndarray, float]:
    """Carve a voxel grid in the object box with the view masks.

    A voxel is kept when its centre projects inside the mask in at least ``vote`` of the views
    that see it inside the image.

    Args:
        box3d: (8, 3) box corners in the object frame.
        views: reference views with masks.
        resolution: voxels along the longest box side.
        vote: fraction of views that must agree.
        margin: box enlargement, as a fraction of its size.

    Returns:
        ``occupancy`` (X, Y, Z) bool, ``origin`` (3,) centre of voxel (0,0,0), ``voxel`` size.
    """
    lo, hi = box3d.min(0), box3d.max(0)
    ext = hi - lo
    lo, hi = lo - margin * ext, hi + margin * ext
    voxel = float((hi - lo).max() / resolution)
    dims = np.maximum(np.ceil((hi - lo) / voxel).astype(int), 1)
    axes = [lo[i] + voxel * (np.arange(dims[i]) + 0.5) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    inside = np.zeros(len(grid), np.int32)
    seen = np.zeros(len(grid), np.int32)
    for v in views:
        uv, z = project(grid, v.K.numpy(), v.T_cam_obj.numpy())
        col = np.floor(uv[:, 0]).astype(int)
        row = np.floor(uv[:, 1]).astype(int)
        ok = (z > 0) & (col >= 0) & (row >= 0) & (col < v.width) & (row < v.height)
        seen += ok
        m = v.mask.numpy() > 0.5
        inside[ok] += m[row[ok], col[ok]]
    occ = (seen > 0) & (inside >= np.ceil(vote * seen))
    return occ.reshape(dims), lo + 0.5 * voxel, voxel


def hull_surface_points(
    box3d: np.ndarray, views: Seq[TrainView], n_points: int, seed: int, resolution: int = 64, vote: float = 0.9
) -> tuple[np.ndarray, np.ndarray]:
    """Points on the visual hull's surface with colours sampled from the views.

    Args:
        box3d: (8, 3) box corners.
        views: reference views.
        n_points: number of points to return.
        seed: random seed (jitter and sub-sampling).
        resolution: voxel resolution of the carving.
        vote: see :func:`carve_hull`.

    Returns:
        ``points`` (n_points, 3) float32 and ``colors`` (n_points, 3) float32 in [0, 1].

    Raises:
        DataError: the masks carve away everything (masks or poses are inconsistent).
    """
    occ, origin, voxel = carve_hull(box3d, views, resolution, vote)
    if occ.sum() == 0:
        raise DataError("<reference masks>", "the visual hull is empty: masks and poses disagree (check the poses and masks of the reference sequence)")
    surface = occ & ~ndimage.binary_erosion(occ, border_value=0)
    idx = np.argwhere(surface)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(idx), size=n_points, replace=len(idx) < n_points)
    pts = origin + voxel * (idx[pick] + rng.uniform(-0.5, 0.5, size=(n_points, 3)))
    colors = np.zeros((n_points, 3))
    counts = np.zeros(n_points)
    for v in views:
        uv, _ = project(pts, v.K.numpy(), v.T_cam_obj.numpy())
        col = np.clip(np.floor(uv[:, 0]).astype(int), 0, v.width - 1)
        row = np.clip(np.floor(uv[:, 1]).astype(int), 0, v.height - 1)
        m = v.mask.numpy()[row, col] > 0.5
        colors[m] += v.image.numpy()[row[m], col[m]]
        counts += m
    colors = np.where(counts[:, None] > 0, colors / np.maximum(counts[:, None], 1), 0.5)
    return pts.astype(np.float32), colors.astype(np.float32)


def box_diameter(box3d: np.ndarray) -> float:
    """Length of the box diagonal (an upper bound of the object diameter)."""
    return float(np.linalg.norm(np.asarray(box3d).max(0) - np.asarray(box3d).min(0)))


__all__ = ["carve_hull", "hull_surface_points", "box_diameter"]
