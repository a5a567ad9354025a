"""Keyframe selection by farthest point sampling of viewing directions (OnePose++ / PG-Pose)."""

from __future__ import annotations

import numpy as np

from pgpose.errors import ShapeError
from pgpose.representations.pointcloud import as_numpy


def camera_centers(T_cam_obj) -> np.ndarray:
    """Camera centres in the object frame, ``c = -R^T t``.

    Shape:
        - T_cam_obj: (N, 4, 4)
        - output: (N, 3) float64
    """
    T = as_numpy(T_cam_obj, "camera_centers.T_cam_obj", (None, 4, 4))
    R, t = T[:, :3, :3], T[:, :3, 3]
    return -np.einsum("nji,nj->ni", R, t)


def view_directions(T_cam_obj, center=None) -> np.ndarray:
    """Unit directions from ``center`` (object origin by default) to each camera centre.

    Shape:
        - T_cam_obj: (N, 4, 4)
        - center: (3,)
        - output: (N, 3) float64

    Raises:
        ShapeError: a camera sits at ``center``.
    """
    c = camera_centers(T_cam_obj)
    if center is not None:
        c = c - as_numpy(center, "view_directions.center", (3,))
    norm = np.linalg.norm(c, axis=1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ShapeError("view_directions: a camera centre coincides with the object centre")
    return c / norm


def fps_views(T_cam_obj, k: int, start: int = 0, center=None) -> np.ndarray:
    """Pick ``k`` views whose viewing directions are farthest apart (greedy FPS on the sphere).

    Starting from view ``start``, each step adds the view whose angular distance to the nearest
    already-chosen view is largest (ties go to the lowest index), so the result is deterministic.

    Args:
        T_cam_obj: reference poses.
        k: number of keyframes; all views are returned when ``k >= N``.
        start: index of the first keyframe.
        center: point the directions are measured from (object origin by default).

    Returns:
        (min(k, N),) int64 view indices in selection order.

    Shape:
        - T_cam_obj: (N, 4, 4)
        - center: (3,)

    Raises:
        ShapeError: ``k < 1``, no poses, or ``start`` out of range.
    """
    d = view_directions(T_cam_obj, center)
    n = len(d)
    if k < 1 or n == 0:
        raise ShapeError(f"fps_views: need k >= 1 and at least one pose, got k={k}, N={n}")
    if not 0 <= start < n:
        raise ShapeError(f"fps_views: start index {start} out of range for {n} poses")
    k = min(k, n)
    chosen = [start]
    angle = np.arccos(np.clip(d @ d[start], -1.0, 1.0))
    for _ in range(k - 1):
        nxt = int(angle.argmax())
        chosen.append(nxt)
        angle = np.minimum(angle, np.arccos(np.clip(d @ d[nxt], -1.0, 1.0)))
    return np.array(chosen, dtype=np.int64)
