"""Tests of keyframe selection by farthest point sampling of view directions."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ShapeError
from pgpose.representations.keyframes import camera_centers, fps_views, view_directions


def look_at(center, target=np.zeros(3)):
    z = target - center
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in the object frame (world->camera)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ center
    return T


def test_camera_centres():
    c = np.array([[0.3, -0.2, 0.5], [0, 0, -1.0]])
    T = np.stack([look_at(x) for x in c])
    np.testing.assert_allclose(camera_centers(T), c, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(view_directions(T), axis=1), 1.0)


def test_fps_spreads_and_is_deterministic():
    rng = np.random.default_rng(0)
    # 40 cameras near +x and 40 near -x, plus one at +z and one at -y: FPS must pick the lone ones.
    near_px = np.array([1.0, 0, 0]) + rng.normal(0, 0.05, (40, 3))
    near_nx = np.array([-1.0, 0, 0]) + rng.normal(0, 0.05, (40, 3))
    centers = np.concatenate([near_px, near_nx, [[0, 0, 1.0]], [[0, -1.0, 0]]]) * 0.6
    T = np.stack([look_at(c) for c in centers])
    idx = fps_views(T, 4)
    assert idx[0] == 0 and len(set(idx.tolist())) == 4
    assert {80, 81} <= set(idx.tolist())
    assert any(40 <= i < 80 for i in idx)
    assert np.array_equal(idx, fps_views(T, 4))
    d = view_directions(T)[idx]
    assert (d @ d.T - 2 * np.eye(4)).max() < 0.2  # pairwise ~orthogonal or opposite
    assert len(fps_views(T, 500)) == len(T)
    with pytest.raises(ShapeError):
        fps_views(T, 0)
