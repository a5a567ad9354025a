"""Voxel carving of a visual hull from multi-view masks, and its re-projection.

The object's 3D box is filled with cubic voxels. A voxel survives when its centre projects
inside the mask in at least ``vote_fraction`` of the views in which it projects into the image
(views where it falls outside the image, or behind the camera, do not vote). The tolerance makes
the hull robust to a few views whose masks miss part of the object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pgpose.errors import ShapeError
from pgpose.segmenters.projection import project_points


@dataclass
class VoxelHull:
    """A carved voxel hull in the object frame.

    Attributes:
        occupancy: (X, Y, Z) bool grid, True for kept voxels.
        origin: (3,) centre of voxel (0, 0, 0), metres, object frame.
        voxel_size: edge length of the cubic voxels, metres.
    """

    occupancy: np.ndarray
    origin: np.ndarray
    voxel_size: float

    def centres(self, surface_only: bool = False) -> np.ndarray:
        """(M, 3) centres of the kept voxels (only those with an empty 6-neighbour if ``surface_only``)."""
        occ = self.occupancy
        if surface_only:
            p = np.pad(occ, 1)
            interior = p[:-2, 1:-1, 1:-1] & p[2:, 1:-1, 1:-1] & p[1:-1, :-2, 1:-1]
            interior &= p[1:-1, 2:, 1:-1] & p[1:-1, 1:-1, :-2] & p[1:-1, 1:-1, 2:]
            occ = occ & ~interior
        return self.origin + np.argwhere(occ) * self.voxel_size


def voxel_grid(box3d: np.ndarray, resolution: int) -> tuple[np.ndarray, float, tuple[int, int, int]]:
    """Cubic voxel centres filling the axis-aligned extent of a 3D box.

    Args:
        box3d: (8, 3) box corners (any (N, 3) points; their axis-aligned bounds are used).
        resolution: voxels along the longest side.

    Returns:
        ``(origin, voxel_size, dims)``: (3,) centre of voxel (0, 0, 0), edge length, and the
        grid dimensions (X, Y, Z).

    Raises:
        ShapeError: ``box3d`` is not (N, 3) or is degenerate, or ``resolution`` < 1.
    """
    box3d = np.asarray(box3d, dtype=np.float64)
    if box3d.ndim != 2 or box3d.shape[1] != 3:
        raise ShapeError(f"voxel_grid: expected (8, 3) box corners, got shape {box3d.shape}")
    if resolution < 1:
        raise ShapeError(f"voxel_grid: resolution must be >= 1, got {resolution}")
    lo, hi = box3d.min(axis=0), box3d.max(axis=0)
    extent = hi - lo
    if extent.max() <= 0:
        raise ShapeError("voxel_grid: the 3D box has zero extent")
    size = float(extent.max()) / resolution
    dims = tuple(max(1, math.ceil(e / size - 1e-9)) for e in extent)
    origin = (lo + hi) / 2 - (np.array(dims) - 1) * size / 2
    return origin, size, dims  # type: ignore[return-value]


def carve_visual_hull(
    masks: list[np.ndarray],
    Ks: list[np.ndarray],
    poses: list[np.ndarray],
    box3d: np.ndarray,
    *,
    resolution: int = 48,
    vote_fraction: float = 0.9,
) -> VoxelHull:
    """Carve the visual hull of the masks inside the object's 3D box.

    Args:
        masks: F (H_f, W_f) bool masks.
        Ks: F (3, 3) intrinsics.
        poses: F (4, 4) ``T_cam_obj`` poses.
        box3d: (8, 3) box corners in the object frame, metres.
        resolution: voxels along the longest box side.
        vote_fraction: fraction of the views seeing a voxel whose mask must contain it, in (0, 1].

    Returns:
        The carved hull (possibly empty).

    Raises:
        ShapeError: the lists differ in length or are empty, or ``vote_fraction`` is out of range.
    """
    if not (len(masks) == len(Ks) == len(poses)) or not masks:
        raise ShapeError(
            f"carve_visual_hull: need equal, non-zero numbers of masks/Ks/poses, got {len(masks)}/{len(Ks)}/{len(poses)}"
        )
    if not 0.0 < vote_fraction <= 1.0:
        raise ShapeError(f"carve_visual_hull: vote_fraction must be in (0, 1], got {vote_fraction}")
    origin, size, dims = voxel_grid(box3d, resolution)
    idx = np.indices(dims).reshape(3, -1).T
    centres = origin + idx * size
    inside = np.zeros(len(centres), dtype=np.int32)
    seen = np.zeros(len(centres), dtype=np.int32)
    for mask, K, T in zip(masks, Ks, poses, strict=True):
        h, w = mask.shape
        uv, z = project_points(centres, K, T)
        with np.errstate(invalid="ignore"):
            col, row = np.floor(uv[:, 0]), np.floor(uv[:, 1])
            vis = (z > 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        seen += vis
        inside[vis] += mask[row[vis].astype(np.int64), col[vis].astype(np.int64)]
    keep = (seen > 0) & (inside >= np.ceil(vote_fraction * seen - 1e-6))
    return VoxelHull(keep.reshape(dims), origin, size)


def hull_silhouette(
    hull: VoxelHull, K: np.ndarray, T_cam_obj: np.ndarray, size: tuple[int, int]
) -> tuple[np.ndarray, int]:
    """Re-project a voxel hull into a view.

    Surface voxel centres are splatted as discs of radius ``r``, the largest projected
    half-diagonal of a voxel, so neighbouring voxels' discs overlap and the silhouette is solid.

    Args:
        hull: the carved hull.
        K: (3, 3) intrinsics of the view.
        T_cam_obj: (4, 4) pose of the view.
        size: (H, W) of the view.

    Returns:
        ``(mask, r)``: (H, W) bool silhouette (slightly dilated by up to ``r`` pixels) and the
        splat radius in pixels.
    """
    h, w = size
    pts = hull.centres(surface_only=True)
    sil = np.zeros((h, w), dtype=np.uint8)
    if len(pts) == 0:
        return sil.astype(bool), 0
    uv, z = project_points(pts, K, T_cam_obj)
    front = z > 0
    if not front.any():
        return sil.astype(bool), 0
    f = float(max(K[0, 0], K[1, 1]))
    r = max(1, math.ceil(0.5 * math.sqrt(3.0) * hull.voxel_size * f / float(z[front].min())))
    uv = uv[front]
    col, row = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
    ok = (col >= -r) & (col < w + r) & (row >= -r) & (row < h + r)
    # Splat on a canvas padded by r so discs of voxels just outside the image still reach in.
    canvas = np.zeros((h + 2 * r, w + 2 * r), dtype=np.uint8)
    canvas[row[ok] + r, col[ok] + r] = 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    canvas = cv2.dilate(canvas, kernel)
    return canvas[r : r + h, r : r + w].astype(bool), r
