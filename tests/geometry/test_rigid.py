"""``rigid_fit``: the least-squares rigid map between paired points."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ShapeError
from pgpose.geometry import rigid_fit, so3_exp


def test_recovers_a_known_motion() -> None:
    import torch

    rng = np.random.default_rng(0)
    X = rng.normal(size=(50, 3))
    R = so3_exp(torch.tensor([0.3, -1.2, 0.7], dtype=torch.float64)).numpy()
    t = np.array([0.1, -0.2, 0.5])
    R_fit, t_fit = rigid_fit(X, X @ R.T + t)
    np.testing.assert_allclose(R_fit, R, atol=1e-12)
    np.testing.assert_allclose(t_fit, t, atol=1e-12)


def test_never_a_reflection() -> None:
    X = np.random.default_rng(1).normal(size=(30, 3))
    R, _ = rigid_fit(X, X * [1.0, 1.0, -1.0])  # the mirror image: the best proper rotation instead
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_shapes_checked() -> None:
    with pytest.raises(ShapeError, match="rigid_fit"):
        rigid_fit(np.zeros((4, 3)), np.zeros((5, 3)))
