"""Least-squares rigid fit of paired 3D points (Kabsch / Umeyama without scale), in NumPy."""

from __future__ import annotations

import numpy as np

from pgpose.errors import ShapeError


def rigid_fit(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation and translation that best map ``X`` onto ``Y`` (least squares, no reflection).

    Args:
        X: (N, 3) points.
        Y: (N, 3) points paired with ``X`` row by row.

    Returns:
        ``(R, t)``, (3, 3) and (3,), minimising ``sum ||R x_i + t - y_i||^2``.

    Raises:
        ShapeError: ``X`` and ``Y`` are not both (N, 3) with N >= 1.
    """
    X = np.asarray(X, np.float64)
    Y = np.asarray(Y, np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or X.shape != Y.shape or len(X) == 0:
        raise ShapeError(f"rigid_fit: expected two (N, 3) point sets of one size, got {X.shape} and {Y.shape}")
    mx, my = X.mean(0), Y.mean(0)
    U, _, Vt = np.linalg.svd((X - mx).T @ (Y - my))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, my - R @ mx
