"""Fitting a pose to its 2D-3D correspondences and the query mask's outline together.

PnP on regressed object coordinates trades depth against rotation: coordinates that shrink
towards the object's centre where the network is unsure put the object too close, and the
reprojection error cannot tell a smaller object from a farther one. The silhouette's area fixes
the distance only as well as the rotation is right (a wedge turned 15 degrees covers a
different area). Here both are fitted at once: the pose minimises the robust reprojection error
of the correspondences plus the distances from the rendered outline's points to the query
mask's outline, by Gauss-Newton on a 6-DoF increment. The rendered outline is lifted to 3D
through the rendered depth once per round (its 3D points slide over the surface as the pose
turns, so each round renders again), and each step matches its projected points to their
nearest points on the mask's outline (point-to-line, the line along the outline).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np
from scipy.spatial import cKDTree

from pgpose.initializers.solve import checked_correspondences, project_with_jacobian
from pgpose.render.fixed import fit_longer_side

if TYPE_CHECKING:
    from pgpose.initializers.verify import SilhouetteScorer


def mask_outline(mask: np.ndarray) -> np.ndarray:
    """Sub-pixel points on a binary mask's outline: the midpoints between 4-neighbours of which
    one is inside and one outside.

    Args:
        mask: (H, W) bool mask.

    Returns:
        (P, 2) continuous pixel coordinates (pixel centres at ``index + 0.5``).
    """
    m = np.asarray(mask, bool)
    pts = []
    ys, xs = np.nonzero(m[:, 1:] != m[:, :-1])  # between (y, x) and (y, x + 1)
    pts.append(np.stack([xs + 1.0, ys + 0.5], 1))
    ys, xs = np.nonzero(m[1:, :] != m[:-1, :])
    pts.append(np.stack([xs + 0.5, ys + 1.0], 1))
    return np.concatenate(pts).astype(np.float64)


def rendered_outline(alpha: np.ndarray, depth: np.ndarray, threshold: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel points where a render's alpha crosses ``threshold`` between 4-neighbours, with
    the depth of the inner pixel.

    Args:
        alpha: (H, W) rendered alpha.
        depth: (H, W) rendered (alpha-normalised) depth.
        threshold: the silhouette's alpha level.

    Returns:
        ``(uv, z)``: (P, 2) continuous pixel coordinates and (P,) depths (only points whose
        inner pixel has a positive depth).
    """
    a = np.asarray(alpha, np.float64)
    d = np.asarray(depth, np.float64)
    uv, z = [], []
    for axis in (1, 0):
        a0 = a[:, :-1] if axis == 1 else a[:-1, :]
        a1 = a[:, 1:] if axis == 1 else a[1:, :]
        d0 = d[:, :-1] if axis == 1 else d[:-1, :]
        d1 = d[:, 1:] if axis == 1 else d[1:, :]
        cross = (a0 > threshold) != (a1 > threshold)
        ys, xs = np.nonzero(cross)
        p, q = a0[ys, xs], a1[ys, xs]
        f = np.clip((p - threshold) / np.where(np.abs(p - q) > 1e-9, p - q, 1e-9), 0.0, 1.0)
        inner = np.where(p > threshold, d0[ys, xs], d1[ys, xs])
        if axis == 1:
            uv.append(np.stack([xs + 0.5 + f, ys + 0.5], 1))
        else:
            uv.append(np.stack([xs + 0.5, ys + 0.5 + f], 1))
        z.append(inner)
    uv_all, z_all = np.concatenate(uv), np.concatenate(z)
    ok = z_all > 0
    return uv_all[ok], z_all[ok]


def _pose_jacobian(P: np.ndarray, Jp: np.ndarray) -> np.ndarray:
    """(M, 2, 6) Jacobian of the pixels under a left increment ``exp([omega, v]) T``: ``dP = omega x P + v``."""
    skew = np.zeros((len(P), 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -P[:, 2], P[:, 1], -P[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = P[:, 2], -P[:, 1], P[:, 0]
    return np.concatenate([Jp @ -skew, Jp], axis=2)


def _huber(e: np.ndarray, delta: float) -> np.ndarray:
    return np.where(e <= delta, 1.0, delta / np.maximum(e, 1e-12))


def fit_contour(
    T_cam_obj: np.ndarray,
    K: np.ndarray,
    mask: np.ndarray,
    scorer: SilhouetteScorer,
    pts2d: np.ndarray,
    pts3d: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    contour_weight: float = 1.0,
    rounds: int = 3,
    steps: int = 5,
    huber_px: float = 3.0,
    max_points: int = 400,
    center: np.ndarray | None = None,
    alpha_threshold: float = 0.5,
) -> np.ndarray:
    """Pose that fits the correspondences and the query mask's outline together.

    Minimises ``sum_i w_i rho(|pi(T X_i) - u_i|) / sum_i w_i + contour_weight * mean_j
    rho(n_j . (pi(T Y_j) - q_j))`` over ``T`` (``rho``: Huber at ``huber_px``; ``Y_j``: points of
    the rendered outline lifted to 3D; ``q_j``: the nearest point of the mask's outline to
    ``Y_j``'s projection, ``n_j`` the direction between them) by ``rounds`` renders of ``steps``
    damped Gauss-Newton steps each. Everything is measured at the scorer's size.

    Args:
        T_cam_obj: (4, 4) starting pose.
        K: (3, 3) intrinsics of the crop.
        mask: (H, W) bool query mask of the crop.
        scorer: a :class:`~pgpose.initializers.verify.SilhouetteScorer` with Gaussians attached.
        pts2d: (M, 2) pixel coordinates in the crop (continuous convention).
        pts3d: (M, 3) object-frame points.
        weights: (M,) confidences; None weighs all alike.
        contour_weight: weight of the outline term against the correspondences.
        rounds: renders (each lifts the rendered outline again).
        steps: Gauss-Newton steps per render.
        huber_px: Huber threshold of both terms (pixels at the scorer's size).
        max_points: outline points used per render (evenly sub-sampled).
        center: (3,) object-frame point about which the correspondences' 3D points may scale:
            with it, ``X_i`` becomes ``center + s (X_i - center)`` with ``s`` fitted too, so
            coordinates regressed too small (or large) change ``s``, not the distance, and the
            outline alone sets the distance. None: no scale.
        alpha_threshold: the rendered alpha taken as the object's outline.

    Returns:
        (4, 4) float64 pose (the start when there is nothing to fit: an empty mask or render).

    Raises:
        ShapeError: mismatched shapes.
    """
    pts2d, pts3d, w = checked_correspondences(pts2d, pts3d, weights, "fit_contour")
    T = np.array(T_cam_obj, np.float64)
    Ks, (sw, sh) = fit_longer_side(K, *mask.shape, scorer.size)
    small = cv2.resize(np.asarray(mask, np.float32), (sw, sh), interpolation=cv2.INTER_AREA) > 0.5
    target = mask_outline(small)
    if len(target) < 8:
        return T
    tree = cKDTree(target)
    u = pts2d * np.array([sw / mask.shape[1], sh / mask.shape[0]])
    w_corr = w / max(w.sum(), 1e-12)
    scaled = center is not None
    c0 = np.zeros(3) if center is None else np.asarray(center, np.float64).reshape(3)
    log_s = 0.0
    for _ in range(int(rounds)):
        out = scorer.render_all(T, K, mask.shape)
        if out is None:
            break
        uv, z = rendered_outline(out["alpha"].numpy(), out["depth"].numpy(), alpha_threshold)
        if len(uv) < 8:
            break
        if len(uv) > max_points:
            keep = np.linspace(0, len(uv) - 1, max_points).astype(int)
            uv, z = uv[keep], z[keep]
        cam = np.linalg.solve(Ks, np.concatenate([uv, np.ones((len(uv), 1))], 1).T).T * z[:, None]
        Y = (cam - T[:3, 3]) @ T[:3, :3]  # object frame
        w_rim = contour_weight / len(Y)
        for _ in range(int(steps)):
            R, t = T[:3, :3], T[:3, 3]
            n_par = 7 if scaled else 6
            A = 1e-6 * np.eye(n_par)
            b = np.zeros(n_par)
            D = np.exp(log_s) * (pts3d - c0)  # scaled offsets from the centre
            P = (c0 + D) @ R.T + t
            front = P[:, 2] > 1e-6
            if front.sum() >= 3:
                p, Jp = project_with_jacobian(P[front], Ks)
                r = p - u[front]
                h = w_corr[front] * _huber(np.linalg.norm(r, axis=1), huber_px)
                J = _pose_jacobian(P[front], Jp)
                if scaled:  # d P / d log s = R D
                    J = np.concatenate([J, (Jp @ (D[front] @ R.T)[:, :, None])], axis=2)
                A += np.einsum("m,mij,mik->jk", h, J, J)
                b += np.einsum("m,mij,mi->j", h, J, r)
            Q = Y @ R.T + t
            front = Q[:, 2] > 1e-6
            if front.sum() >= 3:
                p, Jp = project_with_jacobian(Q[front], Ks)
                _, idx = tree.query(p)
                d = p - target[idx]
                e = np.linalg.norm(d, axis=1)
                n = d / np.maximum(e, 1e-9)[:, None]
                J = np.einsum("mi,mij->mj", n, _pose_jacobian(Q[front], Jp))  # (m, 6)
                if scaled:
                    J = np.concatenate([J, np.zeros((len(J), 1))], axis=1)
                h = w_rim * _huber(e, huber_px)
                A += np.einsum("m,mj,mk->jk", h, J, J)
                b += np.einsum("m,mj,m->j", h, J, e)
            try:
                xi = -np.linalg.solve(A + 1e-3 * np.diag(np.diag(A)), b)
            except np.linalg.LinAlgError:
                return T
            step = np.eye(4)
            step[:3, :3] = cv2.Rodrigues(xi[:3])[0]
            step[:3, 3] = xi[3:6]
            T = step @ T
            if scaled:
                log_s += float(xi[6])
            if np.linalg.norm(xi[:3]) < 1e-5 and np.linalg.norm(xi[3:6]) < 1e-6 * max(T[2, 3], 1e-6):
                break
    return T
