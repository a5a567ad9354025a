"""Tests of back-projection, fusion, filtering, normals and Chamfer distance."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pgpose.errors import ShapeError
from pgpose.representations.pointcloud import (
    PointCloud,
    backproject,
    chamfer,
    estimate_normals,
    fuse,
    nearest_distances,
    project,
    remove_outliers,
    voxel_downsample,
)


def rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


K = np.array([[120.0, 0, 37.3], [0, 110.0, 21.7], [0, 0, 1]])  # off-centre principal point


def test_plane_depth_backprojects_onto_plane():
    # Camera plane n_c . X = d (in camera frame); analytic depth z = d / (n_c . K^-1 [u+.5, v+.5, 1]).
    H, W = 48, 64
    T = pose(rot([1, 2, 3], 0.4), [0.02, -0.01, 0.5])
    n_obj, d_obj = np.array([0.0, 0.0, 1.0]), 0.03  # object plane z = 0.03
    n_c = T[:3, :3] @ n_obj
    d_c = d_obj + n_c @ T[:3, 3]
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T
    depth = d_c / (rays @ n_c)
    pts = backproject(depth, K, T)
    assert pts.dtype == np.float32 and pts.shape == (H * W, 3)
    np.testing.assert_allclose(pts[:, 2], 0.03, atol=1e-6)
    mask = np.zeros((H, W), bool)
    mask[10:20, 5:9] = True
    depth[0, 0] = np.nan
    assert backproject(torch.from_numpy(depth), K, T, mask=torch.from_numpy(mask)).shape == (40, 3)


def test_backproject_project_roundtrip_off_centre():
    rng = np.random.default_rng(0)
    T = pose(rot([0.3, -1, 0.2], 1.1), [0.05, 0.02, 0.7])
    depth = rng.uniform(0.4, 1.0, size=(30, 40))
    depth[rng.random(depth.shape) < 0.2] = 0.0
    pts, pix = backproject(depth, K, T, return_pixels=True)
    uv, z = project(pts, K, T)
    np.testing.assert_allclose(uv, pix + 0.5, atol=1e-4)
    np.testing.assert_allclose(z, depth[pix[:, 1], pix[:, 0]], rtol=1e-5)
    with pytest.raises(ShapeError):
        backproject(depth[0], K, T)


def test_voxel_downsample_and_fuse():
    a = np.array([[0.01, 0.01, 0.01], [0.02, 0.02, 0.02], [0.5, 0.5, 0.5]])
    pc = voxel_downsample(PointCloud(a, np.array([[0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0]]),
                                     np.array([[0, 0, 0], [100, 100, 100], [10, 20, 30]], np.uint8)), 0.1)
    assert len(pc) == 2
    np.testing.assert_allclose(pc.points[0], [0.015] * 3, atol=1e-7)
    np.testing.assert_allclose(pc.normals[0], [0, 2**-0.5, 2**-0.5], atol=1e-6)
    assert pc.colors[0].tolist() == [50, 50, 50] and pc.colors[1].tolist() == [10, 20, 30]
    rng = np.random.default_rng(1)
    clouds = [rng.uniform(0, 1, (500, 3)) for _ in range(3)]
    fused = fuse(clouds, voxel=0.25, outlier_std=None)
    assert len(fused) == 64
    with pytest.raises(ShapeError):
        voxel_downsample(a, 0.0)


def test_remove_outliers():
    rng = np.random.default_rng(2)
    inliers = rng.normal(0, 0.01, (1000, 3))
    outliers = rng.uniform(0.3, 0.5, (10, 3)) * rng.choice([-1, 1], (10, 3))
    kept, keep = remove_outliers(np.concatenate([inliers, outliers]), k=8, std_ratio=2.0)
    assert not keep[1000:].any()
    assert keep[:1000].mean() > 0.95
    assert len(kept) == keep.sum()


def test_normals_pca_oriented():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(2000, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    n = estimate_normals(pts, k=12)
    assert np.all((n * pts).sum(1) > 0.95)  # outward without cameras
    plane = np.c_[rng.uniform(-1, 1, (500, 2)), np.zeros(500)]
    n = estimate_normals(plane, camera_centers=np.array([[0, 0, -3.0], [10, 10, -2.0]]))
    np.testing.assert_allclose(n, np.tile([0, 0, -1.0], (500, 1)), atol=1e-6)


def test_chamfer_known_shapes():
    a = np.zeros((1, 3))
    b = np.array([[1.0, 0, 0], [3.0, 0, 0]])
    assert chamfer(a, b, symmetric=False) == pytest.approx(1.0)
    assert chamfer(b, a, symmetric=False) == pytest.approx(2.0)
    assert chamfer(a, b) == pytest.approx(1.5)
    rng = np.random.default_rng(4)
    s = rng.normal(size=(3000, 3))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    assert chamfer(s, 1.1 * s) == pytest.approx(0.1, abs=2e-3)
    assert chamfer(s, s) == 0.0
    np.testing.assert_allclose(nearest_distances(s, 2 * s), 1.0, atol=0.05)
