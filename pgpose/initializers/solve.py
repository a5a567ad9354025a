"""PnP-RANSAC on 2D-3D correspondences, then Levenberg-Marquardt on the inliers."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from pgpose.errors import ConfigError, ShapeError
from pgpose.geometry.so3 import skew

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


def checked_correspondences(pts2d: np.ndarray, pts3d: np.ndarray, weights: np.ndarray | None, where: str,
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """2D-3D correspondences as float64 arrays, with their shapes checked.

    Args:
        pts2d: (M, 2) pixel coordinates (anything that reshapes to it).
        pts3d: (M, 3) object-frame points.
        weights: (M,) confidences, or None for all ones.
        where: the caller's name, for the error message.

    Returns:
        ``(pts2d (M, 2), pts3d (M, 3), weights (M,))``, float64.

    Raises:
        ShapeError: different numbers of 2D points, 3D points or weights.
    """
    p2 = np.asarray(pts2d, np.float64).reshape(-1, 2)
    p3 = np.asarray(pts3d, np.float64).reshape(-1, 3)
    if len(p2) != len(p3):
        raise ShapeError(f"{where}: {len(p2)} 2D points but {len(p3)} 3D points")
    w = np.ones(len(p2)) if weights is None else np.asarray(weights, np.float64).reshape(-1)
    if len(w) != len(p2):
        raise ShapeError(f"{where}: {len(w)} weights for {len(p2)} correspondences")
    return p2, p3, w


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
    pts2d, pts3d, _ = checked_correspondences(pts2d, pts3d, None, "solve_pnp")
    pts3d = np.ascontiguousarray(pts3d)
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


def project_with_jacobian(P: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of camera-frame points and the projection's Jacobian.

    Args:
        P: (M, 3) camera-frame points in front of the camera.
        K: (3, 3) intrinsics with last row (0, 0, 1) (skew allowed).

    Returns:
        ``(uv, J)``: (M, 2) pixels and (M, 2, 3) ``d uv / d P``.
    """
    fx, sk, fy = K[0, 0], K[0, 1], K[1, 1]
    z = P[:, 2]
    uv = (P @ K.T)[:, :2] / z[:, None]
    J = np.zeros((len(z), 2, 3))
    J[:, 0, 0] = fx / z
    J[:, 0, 1] = sk / z
    J[:, 0, 2] = -(fx * P[:, 0] + sk * P[:, 1]) / z**2
    J[:, 1, 1] = fy / z
    J[:, 1, 2] = -fy * P[:, 1] / z**2
    return uv, J


def refine_rotation(
    T_cam_obj: np.ndarray,
    K: np.ndarray,
    pts2d: np.ndarray,
    pts3d: np.ndarray,
    center: np.ndarray,
    *,
    huber_px: float = 3.0,
    iterations: int = 10,
) -> np.ndarray:
    """Re-solve a pose's rotation about a fixed point by robust Gauss-Newton on the reprojections.

    The object-frame point ``center`` stays where the pose puts it in the camera; only the
    rotation about it changes, to minimise the Huber-weighted reprojection error of the
    correspondences (iteratively reweighted least squares on a left rotation increment). Where
    the distance has been fixed by other means (the silhouette), this removes the part of the
    PnP rotation error that was traded against a wrong depth.

    Args:
        T_cam_obj: (4, 4) starting pose.
        K: (3, 3) intrinsics.
        pts2d: (M, 2) pixel coordinates.
        pts3d: (M, 3) object-frame points (metres).
        center: (3,) object-frame point kept fixed in the camera frame.
        huber_px: reprojection error (px) above which a correspondence's weight falls off as 1/error.
        iterations: Gauss-Newton steps (stops early once the increment is below 1e-6 rad).

    Returns:
        (4, 4) float64 pose with the new rotation and ``R @ center + t`` unchanged (the input
        pose when fewer than 3 correspondences lie in front of the camera).

    Raises:
        ShapeError: mismatched shapes.
    """
    pts2d, pts3d, _ = checked_correspondences(pts2d, pts3d, None, "refine_rotation")
    T = np.array(T_cam_obj, np.float64)
    center = np.asarray(center, np.float64).reshape(3)
    K = np.asarray(K, np.float64)
    R = T[:3, :3].copy()
    c = R @ center + T[:3, 3]
    X = pts3d - center
    for _ in range(int(iterations)):
        Y = X @ R.T  # (M, 3) rotated offsets from the fixed centre
        P = Y + c
        front = P[:, 2] > 1e-9
        if front.sum() < 3:
            break
        P, Y, u = P[front], Y[front], pts2d[front]
        proj, Jp = project_with_jacobian(P, K)
        r = proj - u  # (m, 2)
        e = np.linalg.norm(r, axis=1)
        w = np.where(e <= huber_px, 1.0, huber_px / np.maximum(e, 1e-12))
        # R <- exp(omega) R moves P by omega x Y = -[Y]x omega
        J = Jp @ -skew(torch.from_numpy(Y)).numpy()  # (m, 2, 3)
        A = np.einsum("m,mij,mik->jk", w, J, J)
        b = np.einsum("m,mij,mi->j", w, J, r)
        try:
            omega = -np.linalg.solve(A + 1e-9 * np.eye(3), b)
        except np.linalg.LinAlgError:
            break
        R = cv2.Rodrigues(omega)[0] @ R
        if np.linalg.norm(omega) < 1e-6:
            break
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = c - R @ center
    return out
