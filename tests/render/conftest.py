"""Scene factories and an independent dense renderer for the rasterizer tests."""

from __future__ import annotations

import math

import pytest
import torch

from pgpose.geometry import invert_pose, se3_exp
from pgpose.geometry.camera import PIXEL_CENTER
from pgpose.render.checks import check_inputs
from pgpose.render.outputs import assemble_outputs
from pgpose.render.projection import project_gaussians


def random_scene(n=120, *, seed=0, width=40, height=35, sh_degree=None, dtype=torch.float32,
                 opacity_range=(0.2, 0.95), scale_range=(0.02, 0.12), principal=(13.0, 21.5),
                 focal=(48.0, 61.0)):
    """Gaussians in front of an off-centre camera (fx != fy); returns rasterize() keyword args."""
    g = torch.Generator().manual_seed(seed)
    K = torch.tensor([[focal[0], 0.0, principal[0]], [0.0, focal[1], principal[1]], [0.0, 0.0, 1.0]], dtype=dtype)
    T = se3_exp(torch.tensor([0.1, -0.2, 0.3, 0.2, -0.1, 0.15], dtype=dtype))
    z = 1.5 + torch.rand(n, generator=g, dtype=dtype)
    u = torch.rand(n, generator=g, dtype=dtype) * (width + 6) - 3
    v = torch.rand(n, generator=g, dtype=dtype) * (height + 6) - 3
    p_cam = torch.stack(((u - principal[0]) / focal[0] * z, (v - principal[1]) / focal[1] * z, z), dim=-1)
    means = p_cam @ invert_pose(T)[:3, :3].T + invert_pose(T)[:3, 3]
    lo, hi = scale_range
    scales = torch.exp(math.log(lo) + torch.rand(n, 3, generator=g, dtype=dtype) * (math.log(hi) - math.log(lo)))
    quats = torch.randn(n, 4, generator=g, dtype=dtype)
    opac = opacity_range[0] + torch.rand(n, generator=g, dtype=dtype) * (opacity_range[1] - opacity_range[0])
    if sh_degree is None:
        colors = torch.rand(n, 3, generator=g, dtype=dtype)
    else:
        colors = 0.4 * torch.randn(n, (sh_degree + 1) ** 2, 3, generator=g, dtype=dtype)
    return dict(means=means, quats=quats, scales=scales, opacities=opac, colors=colors, K=K, T_cam_world=T,
                width=width, height=height)


def dense_render(means, quats, scales, opacities, colors, K, T_cam_world, width, height, *, background=None,
                 sh_degree=None, near=0.01):
    """Brute force: every visible Gaussian on every pixel, sequentially front to back (no tiles)."""
    inp = check_inputs(means, quats, scales, opacities, colors, K, T_cam_world, width, height, background,
                       sh_degree, near)
    proj = project_gaussians(inp)
    v, u = torch.meshgrid(torch.arange(height, dtype=means.dtype), torch.arange(width, dtype=means.dtype),
                          indexing="ij")
    u, v = u.reshape(-1), v.reshape(-1)
    trans = torch.ones_like(u)
    acc = torch.zeros(u.shape[0], proj.features.shape[1], dtype=means.dtype)
    done = torch.zeros_like(u, dtype=torch.bool)
    for g in proj.order.tolist():
        (mx, my), (a, b, c) = proj.means2d[g] - PIXEL_CENTER, proj.conics[g]
        dx, dy = u - mx, v - my
        alpha = torch.clamp(proj.opacities[g] * torch.exp(-0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy), max=0.99)
        x0, x1, y0, y1 = proj.bounds[g].tolist()
        inside = (u >= x0) & (u <= x1) & (v >= y0) & (v <= y1)
        use = inside & (alpha >= 1 / 255) & ~done
        new_t = trans * (1 - alpha)
        stop = use & (new_t < 1e-4)
        done = done | stop
        use = use & ~stop
        acc = acc + torch.where(use[:, None], (alpha * trans)[:, None] * proj.features[g], torch.zeros_like(acc))
        trans = torch.where(use, new_t, trans)
    acc = acc.reshape(height, width, -1)
    alpha_img = (1 - trans).reshape(height, width)
    return assemble_outputs(acc, alpha_img, inp, proj.radii, proj.means2d, proj.depths)


@pytest.fixture
def scene():
    """Factory of random scenes (see :func:`random_scene`)."""
    return random_scene


@pytest.fixture
def dense():
    """The brute-force dense renderer."""
    return dense_render
