"""A spin axis: the axis an object's shape is (nearly) a surface of revolution about.

A mug is a cylinder with a handle: turned about its axis, only the handle moves. The learned
correspondences on its texture-free body carry little about that turn (the baked shading does,
and the query's lighting moves it), and the refiner's silhouette term has a narrow basin around
the right turn (the handle's outline) and a plateau elsewhere, so a pose the correspondences set
60 degrees off stays there. :func:`spin_axis` finds such an axis from the record's
``points.ply``; the pose pipeline then scores turns of a refined pose about it by silhouette
(``PipelineConfig.spin_step_deg``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from pgpose.geometry.so3 import so3_exp, so3_log
from pgpose.initializers.symmetry import _icp, centred_sample, hemisphere_axes
from pgpose.segmenters.grabcut import mask_iou


@dataclass(frozen=True)
class SpinAxis:
    """An object-frame axis of near-rotational symmetry.

    Attributes:
        direction: (3,) unit direction.
        point: (3,) a point on the axis (object frame, metres).
        chamfer: the worst mean nearest-neighbour distance, over the checked angles, of the
            points turned about the axis to the points, as a fraction of the diameter.
    """

    direction: np.ndarray
    point: np.ndarray
    chamfer: float

    def turn(self, angle_deg: float) -> np.ndarray:
        """(4, 4) object-frame transform ``S`` turning by ``angle_deg`` about the axis (a pose
        ``T`` turned is ``T @ S``)."""
        R = _rotation(self.direction, angle_deg)
        S = np.eye(4)
        S[:3, :3] = R
        S[:3, 3] = self.point - R @ self.point
        return S


def _rotation(direction: np.ndarray, angle_deg: float) -> np.ndarray:
    """(3, 3) rotation by ``angle_deg`` about the unit ``direction``."""
    return so3_exp(torch.from_numpy(np.asarray(direction, np.float64) * np.radians(angle_deg))[None]).numpy()[0]


def _turn_chamfer(tree, Q: np.ndarray, direction: np.ndarray, point: np.ndarray, angle_deg: float) -> float:
    R = _rotation(direction, angle_deg)
    X = (Q - point) @ R.T + point
    return float(tree.query(X)[0].mean())


def spin_axis(points: np.ndarray, diameter: float, max_chamfer: float = 0.04, axes: int = 300,
              check_deg: tuple[float, ...] = (45.0, 90.0, 135.0, 180.0), sample: int = 3000,
              icp_iterations: int = 15, seed: int = 0) -> SpinAxis | None:
    """The axis about which the object's points nearly map onto themselves at every angle.

    Candidate axes through the centroid are scored by a quarter turn; the best is polished by
    ICP (which moves it off the centroid, onto a mug's body axis rather than between body and
    handle) and accepted when turns by every angle of ``check_deg`` leave the points within
    ``max_chamfer`` of themselves (a box fails at 45 degrees, a wedge at 90).

    Args:
        points: (N, 3) object-frame points (``points.ply``).
        diameter: object diameter (metres); distances are relative to it.
        max_chamfer: largest accepted mean nearest-neighbour distance, fraction of the diameter.
        axes: candidate axes over the hemisphere.
        check_deg: turn angles that must all map the points onto themselves.
        sample: points used (a seeded subsample).
        icp_iterations: ICP steps polishing the quarter turn.
        seed: subsampling seed.

    Returns:
        The :class:`SpinAxis`, or None when the shape has none.

    Raises:
        ShapeError: ``points`` is not (N, 3) with N >= 10.
    """
    c, Q, tree = centred_sample(points, sample, seed, "spin_axis")
    cand = hemisphere_axes(axes)
    scores = [_turn_chamfer(tree, Q, a, np.zeros(3), 90.0) for a in cand]
    a0 = cand[int(np.argmin(scores))]
    R0 = _rotation(a0, 90.0)
    R, t = _icp(tree, Q, R0, icp_iterations)
    w = so3_log(torch.from_numpy(R)[None]).numpy()[0]
    if np.linalg.norm(w) < 1e-6:
        return None
    direction = w / np.linalg.norm(w)
    point = np.linalg.lstsq(np.eye(3) - R, t, rcond=None)[0]  # (I - R) p = t, min-norm (free along the axis)
    point = point - direction * float(point @ direction)
    worst = max(_turn_chamfer(tree, Q, direction, point, ang) for ang in check_deg) / diameter
    if worst > max_chamfer:
        return None
    return SpinAxis(direction, point + c, worst)


def best_shift(silhouette: np.ndarray, mask: np.ndarray, reach: int) -> tuple[float, tuple[int, int]]:
    """The integer image shift (at most ``reach`` px each way) that moves ``silhouette`` onto
    ``mask`` best: ``(IoU, (dx, dy))``, searched in steps of 2 px and then 1 px around the best.

    Shape:
        silhouette (H, W) bool, mask (H, W) bool
    """
    def iou_at(dx: int, dy: int) -> float:
        moved = np.zeros_like(silhouette)
        h, w = silhouette.shape
        moved[max(dy, 0):h + min(dy, 0), max(dx, 0):w + min(dx, 0)] = \
            silhouette[max(-dy, 0):h + min(-dy, 0), max(-dx, 0):w + min(-dx, 0)]
        return mask_iou(moved, mask)

    best = (iou_at(0, 0), (0, 0))
    coarse = range(-(reach // 2) * 2, reach + 1, 2)
    for dy in coarse:
        for dx in coarse:
            if dx or dy:
                best = max(best, (iou_at(dx, dy), (dx, dy)))
    cx, cy = best[1]
    for dy in (cy - 1, cy, cy + 1):
        for dx in (cx - 1, cx, cx + 1):
            if abs(dx) <= reach and abs(dy) <= reach and (dx, dy) != (cx, cy):
                best = max(best, (iou_at(dx, dy), (dx, dy)))
    return best


def aligned_iou(scorer: Any, T_cam_obj: np.ndarray, K: np.ndarray, mask: np.ndarray,
                reach: int) -> tuple[float, np.ndarray]:
    """Silhouette IoU of the pose moved by the image shift (:func:`best_shift`) that fits the
    mask best, and the pose with that shift applied (``scorer``: a
    :class:`~pgpose.initializers.verify.SilhouetteScorer` attached to the record).

    Shape:
        T_cam_obj (4, 4), K (3, 3), mask (H, W) bool
    """
    sil = scorer.silhouette(T_cam_obj, K, mask.shape)
    if sil is None:
        return 0.0, T_cam_obj
    score, (dx, dy) = best_shift(sil, mask, reach)
    moved = np.array(T_cam_obj, np.float64)
    moved[:2, 3] += moved[2, 3] * np.array([dx / K[0, 0], dy / K[1, 1]])
    return score, moved


def score_turns(scorer: Any, axis: SpinAxis, T_cam_obj: np.ndarray, K: np.ndarray, mask: np.ndarray,
                step_deg: float, reach: int) -> tuple[float, np.ndarray, np.ndarray, list[np.ndarray]]:
    """The pose's shifted silhouette IoU and that of its turns about ``axis`` by every multiple of
    ``step_deg``: ``(base, angles (A,), ious (A,), shifted turned poses)``. A pose fitted with a
    part in the wrong place has moved its body to make up for it, hence the shift."""
    angles = np.arange(step_deg, 360.0 - step_deg / 2, step_deg)
    base = aligned_iou(scorer, T_cam_obj, K, mask, reach)[0]
    turned = [aligned_iou(scorer, T_cam_obj @ axis.turn(float(a)), K, mask, reach) for a in angles]
    return base, angles, np.array([t[0] for t in turned]), [t[1] for t in turned]


def far_maxima(angles: np.ndarray, ious: np.ndarray, min_turn_deg: float) -> np.ndarray:
    """Indices of the turns that are local maxima of the IoU (circularly) at least
    ``min_turn_deg`` from the pose: candidates in another basin."""
    far = np.minimum(angles, 360.0 - angles) >= min_turn_deg
    local = (ious >= np.roll(ious, 1)) & (ious >= np.roll(ious, -1))
    return np.flatnonzero(far & local)


def turn_spread(angles: np.ndarray, ious: np.ndarray, pose_iou: float, at_deg: float = 0.0,
                tolerance: float = 0.005) -> float:
    """How far about the spin axis the outline leaves a pose open: the largest turn (degrees,
    0-180) from the pose, at ``at_deg``, to a scored turn whose IoU is within ``tolerance`` of
    the pose's own ``pose_iou``. A mug whose handle is in view has one narrow peak (a spread of
    0 or a step); with the handle hidden, every turn that keeps it hidden fits alike.

    Shape:
        angles (A,) degrees, ious (A,) -> float
    """
    a = np.asarray(angles, np.float64)
    ok = np.asarray(ious, np.float64) >= pose_iou - tolerance
    if not ok.any():
        return 0.0
    return float(np.abs((a[ok] - at_deg + 180.0) % 360.0 - 180.0).max())


__all__ = ["SpinAxis", "aligned_iou", "best_shift", "far_maxima", "score_turns", "spin_axis", "turn_spread"]
