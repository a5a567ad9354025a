"""The joint fit of a pose to its correspondences and the query mask's outline."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers_init import query_view, rot_err_deg

from pgpose.errors import ConfigError, ShapeError
from pgpose.geometry import so3_exp
from pgpose.initializers import PnPConfig
from pgpose.initializers.contour import _pose_jacobian, fit_contour, mask_outline, rendered_outline
from pgpose.initializers.solve import project_with_jacobian
from pgpose.initializers.verify import SilhouetteScorer


def test_mask_outline_lies_between_inside_and_outside_pixels() -> None:
    m = np.zeros((10, 12), bool)
    m[2:6, 3:8] = True  # rows 2..5, columns 3..7: the square's edges at x = 3, 8 and y = 2, 6
    pts = mask_outline(m)
    assert len(pts) == 2 * 4 + 2 * 5
    xs, ys = pts[:, 0], pts[:, 1]
    assert set(np.round(xs[(ys % 1) == 0.5], 6)) == {3.0, 8.0}
    assert set(np.round(ys[(xs % 1) == 0.5], 6)) == {2.0, 6.0}
    assert len(mask_outline(np.zeros((5, 5), bool))) == 0


def test_rendered_outline_finds_the_sub_pixel_crossing() -> None:
    alpha = np.tile(np.array([1.0, 1.0, 0.8, 0.2, 0.0, 0.0]), (4, 1))  # crosses 0.5 half-way between x=2 and x=3
    depth = np.where(alpha > 0, 2.0, 0.0)
    uv, z = rendered_outline(alpha, depth)
    assert len(uv) == 4
    np.testing.assert_allclose(uv[:, 0], 3.0)  # centres 2.5 and 3.5, the crossing half-way
    np.testing.assert_allclose(z, 2.0)  # the inner pixel's depth


def test_pose_jacobian_matches_finite_differences(rng) -> None:
    K = np.array([[300.0, 2.0, 60.0], [0, 310.0, 55.0], [0, 0, 1]])
    P = rng.uniform(-0.05, 0.05, (6, 3)) + [0, 0, 0.4]
    uv, Jp = project_with_jacobian(P, K)
    J = _pose_jacobian(P, Jp)
    eps = 1e-7
    for k in range(6):
        xi = np.zeros(6)
        xi[k] = eps
        R = so3_exp(torch.tensor(xi[:3])).numpy()
        moved, _ = project_with_jacobian(P @ R.T + xi[3:], K)
        np.testing.assert_allclose((moved - uv) / eps, J[:, :, k], rtol=1e-4, atol=1e-3)


def _shrunk_correspondences(record, T, K, rng, shrink=0.9, n=150, noise_px=1.0):
    """Correspondences whose 3D points shrink towards the centre (as regressed coordinates do)."""
    pts = record.gaussians.means.detach().double().numpy()
    c = pts.mean(0)
    sel = pts[rng.choice(len(pts), n)]
    P = sel @ T[:3, :3].T + T[:3, 3]
    uv = (P @ K.T)[:, :2] / P[:, 2:] + rng.normal(0, noise_px, (n, 2))
    return uv, c + shrink * (sel - c), c


def _start(T, c, deg=8.0, depth=1.08):
    R = so3_exp(torch.tensor(np.radians([deg, 0.0, 0.0]))).numpy()
    S = np.eye(4)
    S[:3, :3], S[:3, 3] = R, c - R @ c
    out = T @ S
    out[:3, 3] *= depth
    return out


def test_fit_contour_sets_the_distance_by_the_outline_and_the_rotation_by_the_points(toy_record, rng) -> None:
    img, mask, K, T = query_view(toy_record, 4, 20.0, size=128)
    scorer = SilhouetteScorer(128)
    scorer.attach(toy_record.gaussians)
    uv, X, c = _shrunk_correspondences(toy_record, T, K, rng)
    start = _start(T, c)
    points_only = fit_contour(start, K, mask, scorer, uv, X, contour_weight=0.0)
    fitted = fit_contour(start, K, mask, scorer, uv, X, center=c)
    depth_err = lambda P: abs(P[2, 3] - T[2, 3])  # noqa: E731
    assert depth_err(points_only) > 0.02  # shrunk points alone put the object too close
    assert depth_err(fitted) < 0.002 and rot_err_deg(fitted[:3, :3], T[:3, :3]) < 1.0
    assert scorer.iou(fitted, K, mask) > max(scorer.iou(start, K, mask), 0.98)


def test_fit_contour_keeps_the_pose_without_an_outline(toy_record, rng) -> None:
    img, mask, K, T = query_view(toy_record, 4, 20.0, size=128)
    scorer = SilhouetteScorer(128)
    scorer.attach(toy_record.gaussians)
    uv, X, c = _shrunk_correspondences(toy_record, T, K, rng)
    np.testing.assert_array_equal(fit_contour(T, K, np.zeros_like(mask), scorer, uv, X), T)
    with pytest.raises(ShapeError, match="2D points"):
        fit_contour(T, K, mask, scorer, uv[:5], X)
    with pytest.raises(ShapeError, match="weights"):
        fit_contour(T, K, mask, scorer, uv, X, weights=np.ones(3))
    with pytest.raises(ConfigError, match="contour_rounds"):
        PnPConfig(contour_rounds=-1).check()
