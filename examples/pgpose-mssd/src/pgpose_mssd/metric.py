"""MSSD: Maximum Symmetry-aware Surface Distance (BOP challenge 2019+).

``e = min_S max_x || (R_est x + t_est) - (R_gt S x + t_gt) ||`` over the object's symmetry
transformations ``S`` (the identity when none are given). Unlike ADD, it is governed by the
worst point, which matters for grasping: a gripper collides with the farthest-off surface.
"""

from __future__ import annotations

import numpy as np

from pgpose.registry import register


@register("metric", "mssd")
def mssd(R_est, t_est, R_gt, t_gt, pts, syms=None) -> float:
    """Maximum symmetry-aware surface distance.

    Args:
        R_est, t_est: estimated pose, (3, 3) and (3,).
        R_gt, t_gt: ground-truth pose, (3, 3) and (3,).
        pts: (N, 3) model points.
        syms: optional list of (R (3, 3), t (3,)) symmetry transformations of the object.

    Returns:
        The error in the unit of ``pts``.
    """
    pts = np.asarray(pts, dtype=np.float64)
    est = pts @ np.asarray(R_est, dtype=np.float64).T + np.asarray(t_est, dtype=np.float64).reshape(1, 3)
    syms = syms or [(np.eye(3), np.zeros(3))]
    errs = []
    for R_s, t_s in syms:
        R = np.asarray(R_gt) @ np.asarray(R_s)
        t = np.asarray(R_gt) @ np.asarray(t_s).reshape(3) + np.asarray(t_gt).reshape(3)
        gt = pts @ R.T + t.reshape(1, 3)
        errs.append(np.linalg.norm(est - gt, axis=1).max())
    return float(min(errs))
