"""PnP-RANSAC on 2D-3D correspondences, then Levenberg-Marquardt on the inliers."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pgpose.errors import ConfigError, ShapeError

#: PnP solvers by name (the minimal solver inside RANSAC).
SOLVERS = {"epnp": cv2.SOLVEPNP_EPNP, "sqpnp": cv2.SOLVEPNP_SQPNP, "ap3p": cv2.SOLVEPNP_AP3P, "p3p": cv2.SOLVEPNP_P3P}


@dataclass
class PnPSolution:
    """The outcome of :func:`solve_pnp`.

    Attributes:
        T_cam_obj: (4, 4) float64 pose, or None when RANSAC found no model.
        inliers: (M,) bool inlier flags of the input correspondences.
        reproj_error_px: mean reprojection error of the inliers after refinement (px).
    """

    T_cam_obj: np.ndarray | None
    inliers: np.ndarray
    reproj_error_px: float


def solve_pnp(
    pts2d: np.ndarray,
    pts3d: np.ndarray,
    K: np.ndarray,
    *,
    threshold_px: float = 4.0,
    iterations: int = 1000,
    confidence: float = 0.999,
    solver: str = "sqpnp",
    seed: int = 0,
) -> PnPSolution:
    """Pose from 2D-3D correspondences with ``cv2.solvePnPRansac`` + ``cv2.solvePnPRefineLM``.

    ``pts2d`` and ``K`` share one pixel convention (pgpose's continuous one); the projection
    ``u = fx X / Z + cx`` does not depend on it, so no shift is needed. RANSAC is seeded
    (``cv2.setRNGSeed``) for reproducibility.

    Args:
        pts2d: pixel coordinates.
        pts3d: object-frame points (metres).
        K: intrinsics.
        threshold_px: RANSAC inlier threshold on the reprojection error.
        iterations: RANSAC iterations.
        confidence: RANSAC confidence.
        solver: minimal solver, a key of :data:`SOLVERS`.
        seed: OpenCV RNG seed.

    Returns:
        The pose, inlier flags and the inliers' mean reprojection error.

    Shape:
        pts2d (M, 2), pts3d (M, 3), K (3, 3)

    Raises:
        ShapeError: mismatched shapes.
        ConfigError: unknown solver.
    """
    pts2d = np.asarray(pts2d, dtype=np.float64).reshape(-1, 2)
    pts3d = np.ascontiguousarray(np.asarray(pts3d, dtype=np.float64).reshape(-1, 3))
    if len(pts2d) != len(pts3d):
        raise ShapeError(f"solve_pnp: {len(pts2d)} 2D points but {len(pts3d)} 3D points")
    if solver not in SOLVERS:
        raise ConfigError(f"solve_pnp: unknown solver {solver!r}; known: {sorted(SOLVERS)}")
    n = len(pts2d)
    none = PnPSolution(None, np.zeros(n, bool), float("nan"))
    if n < 4:
        return none
    K = np.asarray(K, dtype=np.float64)
    img = np.ascontiguousarray(pts2d)
    Kcv = K
    cv2.setRNGSeed(seed)
    try:
        ok, rvec, tvec, idx = cv2.solvePnPRansac(
            pts3d, img, Kcv, None, iterationsCount=int(iterations), reprojectionError=float(threshold_px),
            confidence=float(confidence), flags=SOLVERS[solver],
        )
    except cv2.error:
        return none
    if not ok or idx is None or len(idx) < 4:
        return none
    inl = np.zeros(n, bool)
    inl[idx.ravel()] = True
    rvec, tvec = cv2.solvePnPRefineLM(pts3d[inl], img[inl], Kcv, None, rvec, tvec)
    R, _ = cv2.Rodrigues(rvec)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = tvec.ravel()
    proj, _ = cv2.projectPoints(pts3d, rvec, tvec, Kcv, None)
    err = np.linalg.norm(proj.reshape(-1, 2) - img, axis=1)
    inl = err < threshold_px  # inliers of the refined pose
    if inl.sum() < 4 or T[2, 3] <= 0:
        return PnPSolution(None, inl, float("nan"))
    return PnPSolution(T, inl, float(err[inl].mean()))
