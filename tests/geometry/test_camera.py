"""Pinhole helpers and the pixel-centre convention."""

from __future__ import annotations

import torch

from pgpose.geometry import PIXEL_CENTER, backproject_depth, pixel_grid, project_points


def test_backprojection_round_trip_off_centre():
    K = torch.tensor([[80.0, 0.0, 7.3], [0.0, 95.0, 21.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    depth = 1 + torch.rand(12, 17, dtype=torch.float64)
    pts = backproject_depth(depth, K)
    assert torch.allclose(pts[..., 2], depth)
    uv = project_points(pts.reshape(-1, 3), K).reshape(12, 17, 2)
    assert torch.allclose(uv, pixel_grid(12, 17, dtype=torch.float64), atol=1e-12)


def test_pixel_centres_are_half_integer_coordinates():
    grid = pixel_grid(2, 3)
    assert PIXEL_CENTER == 0.5
    assert grid[1, 2].tolist() == [2.5, 1.5]
