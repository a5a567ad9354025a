"""Ranking pose hypotheses by how many 2D-3D correspondences they explain.

The learned correspondences are trained under random relighting, so they keep telling which
side of the object faces the camera where the silhouette cannot (a carton turned end over end,
a wedge turned about its length): a pose explains a correspondence when the 3D point projects
within a few pixels of its 2D pixel. PnP-RANSAC picks the pose with the most such inliers among
its minimal samples; :func:`correspondence_agreement` scores any other pose the same way, so the
PnP pose, the retrieval pose and their near-symmetric turns can be compared on one scale.
"""

from __future__ import annotations

import numpy as np

from pgpose.errors import ShapeError
from pgpose.initializers.solve import checked_correspondences


def correspondence_agreement(T_cam_obj: np.ndarray, K: np.ndarray, pts2d: np.ndarray, pts3d: np.ndarray,
                             weights: np.ndarray | None = None, threshold_px: float = 6.0) -> float:
    """Weighted share of correspondences that ``T_cam_obj`` reprojects within ``threshold_px``.

    Args:
        T_cam_obj: (4, 4) object-to-camera pose.
        K: (3, 3) intrinsics of the image the 2D points are in.
        pts2d: (M, 2) pixel coordinates (continuous convention, as the correspondence sources give).
        pts3d: (M, 3) object-frame points.
        weights: (M,) non-negative confidences; None weighs all alike.
        threshold_px: reprojection error (pixels) below which a correspondence agrees.

    Returns:
        A number in [0, 1]; 0 when there are no correspondences or no weight. Points behind the
        camera never agree.

    Raises:
        ShapeError: mismatched shapes.
    """
    T = np.asarray(T_cam_obj, np.float64)
    K = np.asarray(K, np.float64)
    if T.shape != (4, 4) or K.shape != (3, 3):
        raise ShapeError(f"correspondence_agreement: expected a (4, 4) pose and (3, 3) K, got {T.shape} and {K.shape}")
    p2, p3, w = checked_correspondences(pts2d, pts3d, weights, "correspondence_agreement")
    total = float(w.sum())
    if len(p2) == 0 or total <= 0:
        return 0.0
    pc = p3 @ T[:3, :3].T + T[:3, 3]
    front = pc[:, 2] > 1e-9
    uvw = pc @ K.T
    uv = uvw[:, :2] / np.where(front, uvw[:, 2], 1.0)[:, None]
    ok = front & (np.linalg.norm(uv - p2, axis=1) < threshold_px)
    return float(w[ok].sum() / total)


def rank_by_agreement(poses: list[np.ndarray], K: np.ndarray, pts2d: np.ndarray, pts3d: np.ndarray,
                      weights: np.ndarray | None = None, threshold_px: float = 6.0) -> tuple[list[int], list[float]]:
    """Order ``poses`` by :func:`correspondence_agreement`, highest first (ties keep their order).

    Returns:
        ``(order, scores)``: indices into ``poses`` best first, and every pose's score in input order.
    """
    scores = [correspondence_agreement(T, K, pts2d, pts3d, weights, threshold_px) for T in poses]
    order = sorted(range(len(poses)), key=lambda i: -scores[i])  # sorted() is stable
    return order, scores
