"""Degenerate inputs: no Gaussians, all culled, zero scales; forward and backward stay finite."""

from __future__ import annotations

import pytest
import torch

from pgpose.geometry import perturb_pose
from pgpose.render import rasterize

BACKENDS = ["torch", "cpu"]


def _run(s, backend, bg=None):
    leaves = {k: s[k].clone().requires_grad_() for k in ("means", "quats", "scales", "opacities", "colors")}
    xi = torch.zeros(6, requires_grad=True)
    out = rasterize(**leaves, K=s["K"], T_cam_world=perturb_pose(s["T_cam_world"], xi), width=s["width"],
                    height=s["height"], background=bg, backend=backend)
    loss = sum(out[k].sum() for k in ("rgb", "alpha", "depth", "plane_depth", "normal"))
    loss.backward()
    for k, v in out.items():
        if v.is_floating_point():
            assert torch.isfinite(v).all(), k
    for k, v in leaves.items():
        assert v.grad is not None and torch.isfinite(v.grad).all(), k
    assert torch.isfinite(xi.grad).all()
    return out, leaves, xi


@pytest.mark.parametrize("backend", BACKENDS)
def test_zero_gaussians(scene, backend):
    s = scene(0)
    bg = torch.tensor([0.1, 0.2, 0.3])
    out, _, xi = _run(s, backend, bg)
    assert torch.allclose(out["rgb"], bg.expand(35, 40, 3))
    assert (out["alpha"] == 0).all() and (out["depth"] == 0).all() and out["radii"].shape == (0,)
    assert (xi.grad == 0).all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_all_culled_behind_camera(scene, backend):
    s = scene(20)
    s["means"] = s["means"] @ torch.diag(torch.tensor([1.0, 1.0, -1.0])) - torch.tensor([0.0, 0.0, 5.0])
    s["T_cam_world"] = torch.eye(4)
    out, leaves, _ = _run(s, backend)
    assert (out["radii"] == 0).all() and (out["alpha"] == 0).all()
    assert all((v.grad == 0).all() for v in leaves.values())


@pytest.mark.parametrize("backend", BACKENDS)
def test_zero_scale_and_tiny_opacity(scene, backend):
    s = scene(30, seed=4)
    s["scales"][:10] = 0.0
    s["scales"][10:15, 0] = 0.0
    s["opacities"][15:20] = 0.0
    out, _, _ = _run(s, backend)
    assert (out["radii"][:10] > 0).any()  # a zero-scale Gaussian is a 0.3 px^2 dot, not culled
