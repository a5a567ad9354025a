"""Dense point clouds from rendered depth: back-projection of the Gaussians' planar depth.

Used twice in the build: by planar GS to detect planes on ``G(0)`` (and after each round), and
for the record's ``points.ply`` (paper Eq. 2). Rendering instead of sampling Gaussian centres
keeps only visible, opaque surface (the paper's reason for back-projection).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from pgpose.render import rasterize
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.pointcloud import PointCloud, backproject, remove_outliers, voxel_downsample
from pgpose.representations.views import TrainView


@torch.no_grad()
def render_cloud(
    model: GaussianModel,
    views: Sequence[TrainView],
    *,
    min_alpha: float = 0.8,
    use_masks: bool = True,
    voxel: float | None = None,
    outlier_k: int = 16,
    outlier_std: float = 2.0,
    backend: str = "auto",
) -> PointCloud:
    """Render planar depth and normals from ``views``, back-project and fuse.

    Args:
        model: the Gaussians.
        views: cameras to render from (their masks restrict pixels when ``use_masks``).
        min_alpha: pixels with less rendered opacity are skipped.
        use_masks: also require the reference mask.
        voxel: voxel size of the down-sampling in metres (None: no down-sampling).
        outlier_k: neighbours of the statistical outlier filter (0 disables it).
        outlier_std: standard-deviation ratio of the outlier filter.
        backend: rasterizer backend.

    Returns:
        A :class:`PointCloud` with object-frame points, unit normals and colours.
    """
    pts, nrm, col = [], [], []
    for v in views:
        out = rasterize(model.means, model.quats, model.scales, model.opacities, model.sh, v.K, v.T_cam_obj,
                        v.width, v.height, backend=backend)
        alpha = out["alpha"].numpy()
        keep = alpha > min_alpha
        if use_masks:
            keep &= v.mask.numpy() > 0.5
        depth = out["plane_depth"].numpy().astype(np.float64)
        T = v.T_cam_obj.numpy().astype(np.float64)
        p, pix = backproject(depth, v.K.numpy().astype(np.float64), T, keep, return_pixels=True)
        if len(p) == 0:
            continue
        n_cam = out["normal"].numpy()[pix[:, 1], pix[:, 0]].astype(np.float64)
        n_obj = n_cam @ T[:3, :3]
        n_obj /= np.linalg.norm(n_obj, axis=1, keepdims=True).clip(1e-12)
        pts.append(p)
        nrm.append(n_obj.astype(np.float32))
        col.append(out["rgb"].numpy()[pix[:, 1], pix[:, 0]].astype(np.float32))
    if not pts:
        return PointCloud(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32))
    cloud = PointCloud(np.concatenate(pts), np.concatenate(nrm), np.concatenate(col))
    if voxel is not None and voxel > 0:
        cloud = voxel_downsample(cloud, voxel)
    if outlier_k > 0 and len(cloud) > outlier_k:
        cloud, _ = remove_outliers(cloud, outlier_k, outlier_std)
    return cloud
