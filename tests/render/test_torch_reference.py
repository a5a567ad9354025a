"""The reference backend against a dense brute-force renderer, and gradcheck (pose included)."""

from __future__ import annotations

import pytest
import torch

from pgpose.geometry import PIXEL_CENTER, perturb_pose
from pgpose.render import rasterize

KEYS = ("rgb", "alpha", "depth", "plane_depth", "normal", "distance")


@pytest.mark.parametrize("seed,sh", [(0, None), (1, 2), (2, 3)])
def test_reference_matches_dense(scene, dense, seed, sh):
    # float64: the comparison measures the tiling/termination logic, not float32 round-off
    s = scene(150, seed=seed, width=45, height=38, sh_degree=sh, opacity_range=(0.3, 1.0), dtype=torch.float64)
    bg = torch.tensor([0.2, 0.5, 0.9], dtype=torch.float64)
    ref = rasterize(**s, background=bg, backend="torch")
    brute = dense(**s, background=bg)
    for k in KEYS:
        assert (ref[k] - brute[k]).abs().max() < 1e-5, k
    assert torch.equal(ref["radii"], brute["radii"])
    assert ref["alpha"].max() > 0.9  # the scene exercises saturation / termination


def test_gradcheck_reference_with_pose(scene):
    s = scene(5, seed=3, width=20, height=18, sh_degree=1, dtype=torch.float64, opacity_range=(0.2, 0.7),
              scale_range=(0.05, 0.2))
    T0 = s.pop("T_cam_world")
    weights = {k: torch.rand(*shape, generator=torch.Generator().manual_seed(7), dtype=torch.float64)
               for k, shape in (("rgb", (18, 20, 3)), ("alpha", (18, 20)), ("depth", (18, 20)),
                                ("plane_depth", (18, 20)), ("normal", (18, 20, 3)))}
    names = ("means", "quats", "scales", "opacities", "colors")

    def loss(means, quats, scales, opacities, colors, xi):
        out = rasterize(means, quats, scales, opacities, colors, s["K"], perturb_pose(T0, xi), 20, 18,
                        background=torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64), backend="torch")
        return sum((out[k] * w).sum() for k, w in weights.items())

    inputs = [s[n].clone().requires_grad_() for n in names]
    xi = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(loss, (*inputs, xi), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_plane_depth_is_unbiased_for_a_tilted_plane():
    """A single flat Gaussian: plane depth = ray/plane intersection, expected depth = mean z."""
    K = torch.tensor([[50.0, 0.0, 17.0], [0.0, 55.0, 14.0], [0.0, 0.0, 1.0]])
    angle = torch.tensor(0.5)
    quat = torch.stack((torch.cos(angle / 2), torch.sin(angle / 2), torch.tensor(0.0), torch.tensor(0.0)))[None]
    out = rasterize(torch.tensor([[0.0, 0.0, 2.0]]), quat, torch.tensor([[0.5, 0.5, 1e-6]]), torch.tensor([0.9]),
                    torch.ones(1, 3), K, torch.eye(4), 32, 30, backend="torch")
    normal = torch.tensor([0.0, -torch.sin(angle), torch.cos(angle)])  # rotated local z axis
    v, u = torch.meshgrid(torch.arange(30.0) + PIXEL_CENTER, torch.arange(32.0) + PIXEL_CENTER, indexing="ij")
    rays = torch.stack(((u - 17) / 50, (v - 14) / 55, torch.ones_like(u)), -1)
    truth = (normal @ torch.tensor([0.0, 0.0, 2.0])) / (rays @ normal)
    m = out["alpha"] > 0.5
    assert m.sum() > 100
    assert torch.allclose(out["plane_depth"][m], truth[m], rtol=1e-5)
    assert torch.allclose(out["depth"][m], torch.full_like(truth[m], 2.0), rtol=1e-5)
    n_img = out["normal"][m] / out["alpha"][m][:, None]
    assert torch.allclose(n_img, -normal.expand_as(n_img), atol=1e-5)  # faces the camera
