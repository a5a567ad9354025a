"""Ranking hypotheses by how many correspondences they reproject."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ShapeError
from pgpose.initializers.agreement import correspondence_agreement, rank_by_agreement

K = np.array([[200.0, 0, 64], [0, 200.0, 64], [0, 0, 1]])


def _pose(angle_deg: float = 0.0, z: float = 0.5) -> np.ndarray:
    a = np.radians(angle_deg)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    T[2, 3] = z
    return T


def _corr(T: np.ndarray, n: int = 200, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    X = np.random.default_rng(seed).uniform(-0.05, 0.05, (n, 3))
    pc = X @ T[:3, :3].T + T[:3, 3]
    uv = pc @ K.T
    return uv[:, :2] / uv[:, 2:], X


def test_true_pose_explains_every_correspondence_and_a_turn_few() -> None:
    T = _pose(10.0)
    p2, p3 = _corr(T)
    assert correspondence_agreement(T, K, p2, p3) == 1.0
    assert correspondence_agreement(T @ _pose(180.0, 0.0), K, p2, p3) < 0.2
    noisy = p2 + np.where(np.arange(len(p2))[:, None] < 50, 30.0, 0.0)  # a quarter of them off by 42 px
    assert correspondence_agreement(T, K, noisy, p3) == pytest.approx(0.75)
    w = np.where(np.arange(len(p2)) < 50, 3.0, 1.0)  # weights count: the bad quarter now weighs half
    assert correspondence_agreement(T, K, noisy, p3, w) == pytest.approx(0.5)


def test_threshold_points_behind_the_camera_and_empty_input() -> None:
    T = _pose()
    p2, p3 = _corr(T)
    shifted = p2 + [5.0, 0.0]
    assert correspondence_agreement(T, K, shifted, p3, threshold_px=6.0) == 1.0
    assert correspondence_agreement(T, K, shifted, p3, threshold_px=4.0) == 0.0
    mirrored = T.copy()
    mirrored[:3, :3] *= -1
    mirrored[:3, 3] *= -1
    assert correspondence_agreement(mirrored, K, p2, p3) == 0.0
    assert correspondence_agreement(T, K, np.zeros((0, 2)), np.zeros((0, 3))) == 0.0
    assert correspondence_agreement(T, K, p2, p3, np.zeros(len(p2))) == 0.0


def test_rank_is_best_first_and_stable() -> None:
    T = _pose(20.0)
    p2, p3 = _corr(T)
    far = T @ _pose(90.0, 0.0)
    order, scores = rank_by_agreement([far, T, far, T], K, p2, p3)
    assert order == [1, 3, 0, 2] and scores[1] == scores[3] == 1.0


def test_shape_errors_name_the_problem() -> None:
    p2, p3 = _corr(_pose())
    with pytest.raises(ShapeError, match="2D points but"):
        correspondence_agreement(_pose(), K, p2[:-1], p3)
    with pytest.raises(ShapeError, match="weights"):
        correspondence_agreement(_pose(), K, p2, p3, np.ones(3))
    with pytest.raises(ShapeError, match=r"\(4, 4\) pose"):
        correspondence_agreement(np.eye(3), K, p2, p3)
