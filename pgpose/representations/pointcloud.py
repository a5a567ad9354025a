"""Dense object point clouds: back-projection, fusion, filtering, normals and Chamfer distance.

Inputs may be NumPy arrays or torch tensors (any device); outputs are NumPy. Point coordinates
are returned as float32 ``(N, 3)``; distances are float64. Computation is done in float64.

Pixel convention: pixel ``(u, v)`` (column, row) covers ``[u, u+1) x [v, v+1)`` and its centre,
``(u + 0.5, v + 0.5)``, is the point that is back-projected (paper Eq. 2 with pixel centres).
The rasterizer in :mod:`pgpose.render` samples pixel centres the same way, so a depth map it
renders back-projects onto the surface it was rendered from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from pgpose.errors import ShapeError
from pgpose.types import check_K, check_pose


def as_numpy(x, name: str, shape: tuple[int | None, ...] | None = None, dtype=np.float64) -> np.ndarray:
    """Convert an array or tensor to NumPy ``dtype`` and check its shape (``None`` = any size).

    Raises:
        ShapeError: the shape does not match.
    """
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    a = np.asarray(x, dtype=dtype)
    if shape is not None and (a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape, strict=True))):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ShapeError(f"{name}: expected shape {want}, got {a.shape}")
    return a


@dataclass
class PointCloud:
    """Points with optional per-point normals and colours.

    Attributes:
        points: (N, 3) float32 positions.
        normals: (N, 3) float32 unit normals, or None.
        colors: (N, 3) uint8 RGB, or None. Float colours given to the constructor are read as
            [0, 1] and converted to uint8.
    """

    points: np.ndarray
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.points = as_numpy(self.points, "PointCloud.points", (None, 3), np.float32)
        n = len(self.points)
        if self.normals is not None:
            self.normals = as_numpy(self.normals, "PointCloud.normals", (n, 3), np.float32)
        if self.colors is not None:
            c = as_numpy(self.colors, "PointCloud.colors", (n, 3), None)
            is_float = c.dtype.kind == "f"
            c = c.astype(np.float64)
            if is_float:
                c = c * 255.0
            self.colors = np.clip(np.round(c), 0, 255).astype(np.uint8)

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, index: np.ndarray) -> PointCloud:
        """The points picked by a boolean mask or an integer index."""
        return PointCloud(
            self.points[index],
            None if self.normals is None else self.normals[index],
            None if self.colors is None else self.colors[index],
        )


def backproject(depth, K, T_cam_obj, mask=None, *, return_pixels: bool = False):
    """Lift a depth map to 3D points in the object frame (paper Eq. 2 at pixel centres).

    ``p_cam = D(u, v) K^-1 [u + 0.5, v + 0.5, 1]^T`` and ``p_obj = T_cam_obj^-1 p_cam``. Pixels
    with non-finite or non-positive depth, or outside ``mask``, are skipped. ``D`` is the z-depth
    along the optical axis (not the ray length).

    Args:
        depth: z-depth in metres.
        K: intrinsics (principal point anywhere).
        T_cam_obj: object-to-camera pose.
        mask: bool, pixels to keep; all valid pixels when None.
        return_pixels: also return the ``(u, v)`` integer pixel of every point.

    Returns:
        ``points`` (M, 3) float32 in the object frame, and with ``return_pixels`` also
        ``pixels`` (M, 2) int64 columns ``(u, v)``.

    Shape:
        - depth: (H, W)
        - K: (3, 3)
        - T_cam_obj: (4, 4)
        - mask: (H, W)
    """
    D = as_numpy(depth, "backproject.depth", (None, None))
    K = check_K(as_numpy(K, "backproject.K"), "backproject.K")
    T = check_pose(as_numpy(T_cam_obj, "backproject.T_cam_obj"), "backproject.T_cam_obj")
    valid = np.isfinite(D) & (D > 0)
    if mask is not None:
        m = as_numpy(mask, "backproject.mask", D.shape, bool)
        valid &= m
    v, u = np.nonzero(valid)
    z = D[v, u]
    pix = np.stack([u + 0.5, v + 0.5, np.ones_like(z)], axis=1)
    p_cam = (pix @ np.linalg.inv(K).T) * z[:, None]
    R, t = T[:3, :3], T[:3, 3]
    p_obj = ((p_cam - t) @ R).astype(np.float32)
    if return_pixels:
        return p_obj, np.stack([u, v], axis=1).astype(np.int64)
    return p_obj


def project(points, K, T_cam_obj) -> tuple[np.ndarray, np.ndarray]:
    """Project object-frame points into an image (inverse of :func:`backproject`).

    Returns:
        ``uv`` (N, 2) float64 continuous pixel coordinates (pixel centres at ``i + 0.5``) and
        ``z`` (N,) float64 camera depths.

    Shape:
        - points: (N, 3)
        - K: (3, 3)
        - T_cam_obj: (4, 4)
    """
    P = as_numpy(points, "project.points", (None, 3))
    K = check_K(as_numpy(K, "project.K"), "project.K")
    T = check_pose(as_numpy(T_cam_obj, "project.T_cam_obj"), "project.T_cam_obj")
    pc = P @ T[:3, :3].T + T[:3, 3]
    z = pc[:, 2]
    uvw = pc @ K.T
    return uvw[:, :2] / z[:, None], z


def voxel_downsample(cloud: PointCloud | np.ndarray, voxel: float) -> PointCloud:
    """Average the points (normals, colours) that fall in the same cubic voxel.

    Args:
        cloud: a :class:`PointCloud` or (N, 3) points.
        voxel: voxel edge length in metres (> 0).

    Returns:
        One point per occupied voxel, ordered by first occurrence; averaged normals are
        re-normalised.

    Raises:
        ShapeError: a non-positive voxel size.
    """
    pc = cloud if isinstance(cloud, PointCloud) else PointCloud(cloud)
    if not voxel > 0:
        raise ShapeError(f"voxel_downsample: voxel size must be positive, got {voxel}")
    if len(pc) == 0:
        return pc
    P = pc.points.astype(np.float64)
    keys = np.floor((P - P.min(0)) / voxel).astype(np.int64)
    _, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(first)  # voxel ids in order of first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    inv = rank[inv]
    m = len(first)
    count = np.bincount(inv, minlength=m)[:, None].astype(np.float64)

    def mean(a: np.ndarray) -> np.ndarray:
        out = np.zeros((m, a.shape[1]))
        np.add.at(out, inv, a.astype(np.float64))
        return out / count

    normals = None
    if pc.normals is not None:
        n = mean(pc.normals)
        normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    colors = None if pc.colors is None else np.round(mean(pc.colors)).astype(np.uint8)
    return PointCloud(mean(P), normals, colors)


def remove_outliers(cloud: PointCloud | np.ndarray, k: int = 16, std_ratio: float = 2.0) -> tuple[PointCloud, np.ndarray]:
    """Statistical outlier removal: drop points whose mean distance to their ``k`` nearest
    neighbours exceeds the mean of that statistic by more than ``std_ratio`` standard deviations.

    Args:
        cloud: a :class:`PointCloud` or (N, 3) points.
        k: neighbours per point.
        std_ratio: threshold in standard deviations.

    Returns:
        The kept points and the (N,) bool keep-mask.
    """
    pc = cloud if isinstance(cloud, PointCloud) else PointCloud(cloud)
    n = len(pc)
    if n <= k:
        return pc, np.ones(n, dtype=bool)
    dist, _ = cKDTree(pc.points.astype(np.float64)).query(pc.points, k=k + 1)
    mean_d = dist[:, 1:].mean(axis=1)
    keep = mean_d <= mean_d.mean() + std_ratio * mean_d.std()
    return pc.subset(keep), keep


def estimate_normals(points, k: int = 16, camera_centers=None) -> np.ndarray:
    """Unit normals by local PCA: the eigenvector of the smallest eigenvalue of the covariance of
    each point's ``k`` nearest neighbours.

    Args:
        points: the cloud.
        k: neighbourhood size (including the point itself).
        camera_centers: camera centres in the same frame; each normal is flipped to face the
            nearest camera. Without cameras, normals face away from the cloud's centroid.

    Returns:
        (N, 3) float32 unit normals.

    Shape:
        - points: (N, 3)
        - camera_centers: (C, 3)
    """
    P = as_numpy(points, "estimate_normals.points", (None, 3))
    n = len(P)
    if n < 3:
        raise ShapeError(f"estimate_normals: need at least 3 points, got {n}")
    k = min(k, n)
    _, idx = cKDTree(P).query(P, k=k)
    nb = P[idx]  # (N, k, 3)
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    if camera_centers is not None:
        C = as_numpy(camera_centers, "estimate_normals.camera_centers", (None, 3))
        _, nearest = cKDTree(C).query(P)
        view = C[nearest] - P
    else:
        view = P - P.mean(axis=0)
    flip = (normals * view).sum(axis=1) < 0
    normals[flip] *= -1
    return normals.astype(np.float32)


def fuse(
    clouds: list[PointCloud | np.ndarray],
    voxel: float | None = None,
    *,
    outlier_k: int = 16,
    outlier_std: float | None = 2.0,
) -> PointCloud:
    """Merge per-view clouds, voxel-downsample, then drop statistical outliers.

    Normals and colours are kept only when every input cloud has them.

    Args:
        clouds: per-view clouds in a common frame.
        voxel: voxel size in metres; no downsampling when None.
        outlier_k: neighbours for :func:`remove_outliers`.
        outlier_std: threshold for :func:`remove_outliers`; no filtering when None.

    Returns:
        The fused cloud.

    Raises:
        ShapeError: an empty list.
    """
    if not clouds:
        raise ShapeError("fuse: need at least one point cloud")
    pcs = [c if isinstance(c, PointCloud) else PointCloud(c) for c in clouds]
    normals = np.concatenate([c.normals for c in pcs]) if all(c.normals is not None for c in pcs) else None
    colors = np.concatenate([c.colors for c in pcs]) if all(c.colors is not None for c in pcs) else None
    out = PointCloud(np.concatenate([c.points for c in pcs]), normals, colors)
    if voxel is not None:
        out = voxel_downsample(out, voxel)
    if outlier_std is not None:
        out, _ = remove_outliers(out, outlier_k, outlier_std)
    return out


def nearest_distances(src, dst) -> np.ndarray:
    """Distance from every point of ``src`` to its nearest neighbour in ``dst``.

    Shape:
        - src: (N, 3)
        - dst: (M, 3)
        - output: (N,) float64
    """
    a = as_numpy(src, "nearest_distances.src", (None, 3))
    b = as_numpy(dst, "nearest_distances.dst", (None, 3))
    if len(b) == 0:
        raise ShapeError("nearest_distances: the target cloud is empty")
    return cKDTree(b).query(a)[0]


def chamfer(a, b, *, symmetric: bool = True) -> float:
    """Chamfer distance (metres, not squared).

    Symmetric: ``(mean_a d(a, B) + mean_b d(b, A)) / 2``. One-sided (``symmetric=False``):
    ``mean_a d(a, B)``, i.e. how far ``a`` lies from ``b`` (accuracy of ``a`` against ``b``).

    Shape:
        - a: (N, 3)
        - b: (M, 3)
    """
    ab = nearest_distances(a, b).mean()
    if not symmetric:
        return float(ab)
    return float(0.5 * (ab + nearest_distances(b, a).mean()))
