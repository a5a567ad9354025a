"""Pose error metrics with the BOP toolkit's formulas and argument order.

All functions are pure and take NumPy arrays: rotations ``R`` (3, 3), translations ``t`` (3,) or
(3, 1) in the same unit as the model points ``pts`` (N, 3) (metres in pgpose). Registered under
kind ``metric`` so that evaluation code can look them up by name.

References: Hodan et al., "On Evaluation of 6D Object Pose Estimation" (ECCVW 2016) and the
BOP toolkit (``add``, ``adi``, ``re``, ``te``, ``proj``).

For a symmetric object (a ``symmetric`` flag, no symmetry group given) the rotation,
translation and projection errors of :func:`pose_errors` are taken against :func:`symmetric_equivalent`: the
ground-truth pose turned by the object's own symmetry to the one nearest the estimate, found by
fitting the model from the estimate onto the ground-truth points. So a bottle turned about its
axis has no rotation error, as it has no ADD-S error.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from pgpose.errors import ShapeError
from pgpose.geometry.rigid import rigid_fit
from pgpose.registry import register


def _check(R: np.ndarray, t: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    if R.shape != (3, 3):
        raise ShapeError(f"{name}: expected a (3, 3) rotation, got {R.shape}")
    if t.shape != (3,):
        raise ShapeError(f"{name}: expected a translation of 3 values, got {t.shape}")
    return R, t


def _check_pts(pts: np.ndarray) -> np.ndarray:
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ShapeError(f"pts: expected (N, 3) model points with N > 0, got {pts.shape}")
    return pts


def transform_pts(pts: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Apply ``x -> R x + t`` to (N, 3) points."""
    return pts @ np.asarray(R).T + np.asarray(t).reshape(1, 3)


@register("metric", "add")
def add(R_est: np.ndarray, t_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray, pts: np.ndarray) -> float:
    """Average Distance of model points (ADD), for objects without symmetry.

    Args:
        R_est, t_est: estimated pose, shapes (3, 3) and (3,).
        R_gt, t_gt: ground-truth pose, shapes (3, 3) and (3,).
        pts: (N, 3) model points.

    Returns:
        Mean distance between corresponding transformed points (unit of ``pts``/``t``).
    """
    R_est, t_est = _check(R_est, t_est, "estimate")
    R_gt, t_gt = _check(R_gt, t_gt, "ground truth")
    pts = _check_pts(pts)
    return float(np.linalg.norm(transform_pts(pts, R_est, t_est) - transform_pts(pts, R_gt, t_gt), axis=1).mean())


@register("metric", "adi")
def adi(R_est: np.ndarray, t_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray, pts: np.ndarray) -> float:
    """ADD-S (ADI): mean distance from each ground-truth point to the closest estimated point.

    Used for symmetric objects; the nearest neighbours come from a KD-tree. Arguments as in
    :func:`add`.
    """
    R_est, t_est = _check(R_est, t_est, "estimate")
    R_gt, t_gt = _check(R_gt, t_gt, "ground truth")
    pts = _check_pts(pts)
    pts_est = transform_pts(pts, R_est, t_est)
    pts_gt = transform_pts(pts, R_gt, t_gt)
    dists, _ = cKDTree(pts_est).query(pts_gt, k=1)
    return float(dists.mean())


@register("metric", "re")
def re(R_est: np.ndarray, R_gt: np.ndarray) -> float:
    """Rotation error in degrees: the angle of ``R_est R_gt^T``."""
    R_est = np.asarray(R_est, dtype=np.float64)
    R_gt = np.asarray(R_gt, dtype=np.float64)
    if R_est.shape != (3, 3) or R_gt.shape != (3, 3):
        raise ShapeError(f"re: expected two (3, 3) rotations, got {R_est.shape} and {R_gt.shape}")
    cos = (np.trace(R_est @ R_gt.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


@register("metric", "te")
def te(t_est: np.ndarray, t_gt: np.ndarray) -> float:
    """Translation error: Euclidean distance between the translations."""
    return float(np.linalg.norm(np.asarray(t_est, dtype=np.float64).reshape(3) - np.asarray(t_gt, dtype=np.float64).reshape(3)))


def project(pts: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Project (N, 3) camera-frame points with (3, 3) ``K`` to (N, 2) pixel coordinates."""
    uvw = pts @ np.asarray(K, dtype=np.float64).T
    return uvw[:, :2] / uvw[:, 2:3]


@register("metric", "proj")
def proj(R_est: np.ndarray, t_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray, K: np.ndarray, pts: np.ndarray) -> float:
    """Mean 2D projection distance of the model points in pixels (Proj2D, BOP's ``proj``)."""
    R_est, t_est = _check(R_est, t_est, "estimate")
    R_gt, t_gt = _check(R_gt, t_gt, "ground truth")
    pts = _check_pts(pts)
    p_est = project(transform_pts(pts, R_est, t_est), K)
    p_gt = project(transform_pts(pts, R_gt, t_gt), K)
    return float(np.linalg.norm(p_est - p_gt, axis=1).mean())


def symmetric_equivalent(R_est: np.ndarray, t_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray, pts: np.ndarray,
                         iterations: int = 30, tolerance: float = 0.02) -> tuple[np.ndarray, np.ndarray, bool]:
    """The ground-truth pose made equivalent by the object's symmetry and nearest the estimate.

    The model points, starting at the estimate, are fitted onto the ground-truth points by ICP
    (closest points, then the best rigid fit, ``iterations`` times). Where the fit ends with
    the model lying on itself (the mean closest-point distance, both ways, at most ``tolerance``
    times the points' extent; the points' spacing keeps it above 0 even on a true symmetry) the
    fitted pose is one of the object's symmetries applied to the ground truth; otherwise the
    fit found no symmetry there and the ground truth is returned as it is.

    Args:
        R_est, t_est: estimated pose, shapes (3, 3) and (3,).
        R_gt, t_gt: ground-truth pose, shapes (3, 3) and (3,).
        pts: (N, 3) model points.
        iterations: ICP steps at most.
        tolerance: largest mean closest-point distance of an equivalent pose, as a fraction of
            the points' diameter (the largest extent of their bounding box).

    Returns:
        ``(R, t, found)``: the equivalent ground-truth pose and whether the fit found one
        (False: ``(R_gt, t_gt)`` unchanged).
    """
    R_est, t_est = _check(R_est, t_est, "estimate")
    R_gt, t_gt = _check(R_gt, t_gt, "ground truth")
    pts = _check_pts(pts)
    target = transform_pts(pts, R_gt, t_gt)
    tree = cKDTree(target)
    R, t = R_est.copy(), t_est.copy()
    for _ in range(iterations):
        _, j = tree.query(transform_pts(pts, R, t), k=1)
        R_new, t_new = rigid_fit(pts, target[j])
        done = np.abs(R_new - R).max() < 1e-9 and np.abs(t_new - t).max() < 1e-12
        R, t = R_new, t_new
        if done:
            break
    # the fitted pose lies on the ground truth's points both ways (ADD-S), not only where it was put
    size = float(np.ptp(pts, axis=0).max())
    if max(adi(R, t, R_gt, t_gt, pts), adi(R_gt, t_gt, R, t, pts)) > tolerance * size:
        return R_gt, t_gt, False
    return R, t, True


def add_s_correct(error: float, diameter: float, fraction: float = 0.1) -> bool:
    """ADD(S)@``fraction``d: whether ``error`` is below ``fraction * diameter``."""
    return bool(error < fraction * diameter)


def cm_degree_correct(R_est: np.ndarray, t_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray, cm: float, deg: float) -> bool:
    """The n cm / n degree criterion: translation error < ``cm`` cm and rotation error < ``deg`` degrees.

    Translations are in metres.
    """
    return bool(te(t_est, t_gt) < cm / 100.0 and re(R_est, R_gt) < deg)


def pose_errors(
    T_est: np.ndarray,
    T_gt: np.ndarray,
    pts: np.ndarray,
    K: np.ndarray,
    diameter: float,
    symmetric: bool,
) -> dict[str, float | bool]:
    """Every metric pgpose reports for one estimate.

    Args:
        T_est: (4, 4) estimated ``T_cam_obj``.
        T_gt: (4, 4) ground-truth ``T_cam_obj``.
        pts: (N, 3) model points in metres.
        K: (3, 3) intrinsics of the image the pose refers to.
        diameter: object diameter in metres.
        symmetric: use ADD-S instead of ADD, and measure the rotation, translation and
            projection errors against :func:`symmetric_equivalent` of the ground truth.

    Returns:
        ``adds`` (ADD or ADD-S in metres, per ``symmetric``), ``add``, ``re_deg``, ``te_cm``,
        ``proj2d_px`` and the booleans ``adds_0.1d``, ``1cm1deg``, ``3cm3deg``, ``5cm5deg``,
        ``proj2d_5px``.
    """
    T_est = np.asarray(T_est, dtype=np.float64)
    T_gt = np.asarray(T_gt, dtype=np.float64)
    Re, tE, Rg, tg = T_est[:3, :3], T_est[:3, 3], T_gt[:3, :3], T_gt[:3, 3]
    e_add = add(Re, tE, Rg, tg, pts)
    e_adds = adi(Re, tE, Rg, tg, pts) if symmetric else e_add
    if symmetric:  # the cm-degree and projection errors against the equivalent ground truth, as ADD-S is
        Rg, tg, _ = symmetric_equivalent(Re, tE, Rg, tg, pts)
    e_proj = proj(Re, tE, Rg, tg, K, pts)
    out: dict[str, float | bool] = {
        "adds": e_adds,
        "add": e_add,
        "re_deg": re(Re, Rg),
        "te_cm": te(tE, tg) * 100.0,
        "proj2d_px": e_proj,
        "adds_0.1d": add_s_correct(e_adds, diameter),
        "proj2d_5px": bool(e_proj < 5.0),
    }
    for n in (1, 3, 5):
        out[f"{n}cm{n}deg"] = cm_degree_correct(Re, tE, Rg, tg, n, n)
    return out
