"""SH basis: orthonormality (exact quadrature) and the 3DGS colour convention in rendering."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pgpose.render import rasterize, sh_basis
from pgpose.render.sh import eval_sh


def test_basis_is_orthonormal():
    # Gauss-Legendre in cos(theta) x uniform phi is exact for the degree <= 6 products needed here.
    x, w = np.polynomial.legendre.leggauss(8)
    phi = np.arange(16) * 2 * math.pi / 16
    ct, ph = np.meshgrid(x, phi, indexing="ij")
    st = np.sqrt(1 - ct ** 2)
    dirs = torch.tensor(np.stack((st * np.cos(ph), st * np.sin(ph), ct), -1).reshape(-1, 3))
    weights = torch.tensor(np.repeat(w, 16) * 2 * math.pi / 16)
    Y = sh_basis(dirs, 3)
    gram = (Y * weights[:, None]).T @ Y
    assert torch.allclose(gram, torch.eye(16, dtype=torch.float64), atol=1e-12)


def test_eval_sh_clamps_and_uses_only_requested_degree():
    coeffs = torch.randn(5, 16, 3, generator=torch.Generator().manual_seed(0))
    dirs = torch.nn.functional.normalize(torch.randn(5, 3, generator=torch.Generator().manual_seed(1)), dim=-1)
    low = eval_sh(coeffs, dirs, 1)
    assert torch.allclose(low, eval_sh(coeffs[:, :4], dirs, 1))
    assert (eval_sh(coeffs, dirs, 3) >= 0).all()


@pytest.mark.parametrize("backend", ["torch", "cpu"])
@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_rendered_colour_follows_view_direction(backend, degree):
    """One opaque Gaussian: the centre pixel shows SH(dir from camera centre to mean) + 0.5."""
    coeffs = 0.2 * torch.randn(1, 16, 3, generator=torch.Generator().manual_seed(degree))
    T = torch.eye(4)
    T[:3, 3] = torch.tensor([0.2, -0.1, 0.0])  # camera centre at (-0.2, 0.1, 0)
    mean = torch.tensor([[0.1, 0.3, 2.0]])
    K = torch.tensor([[40.0, 0.0, 9.0], [0.0, 40.0, 9.0], [0.0, 0.0, 1.0]])
    uv = (K @ (mean[0] + T[:3, 3])) / (mean[0, 2] + T[2, 3])
    out = rasterize(mean, torch.tensor([[1.0, 0, 0, 0]]), torch.full((1, 3), 0.05), torch.tensor([0.99]),
                    coeffs[:, : (degree + 1) ** 2], K, T, 20, 20, backend=backend)
    d = mean[0] - torch.tensor([-0.2, 0.1, 0.0])
    expected = eval_sh(coeffs, (d / d.norm())[None], degree)[0]
    pix = out["rgb"][round(uv[1].item()), round(uv[0].item())]
    a = out["alpha"][round(uv[1].item()), round(uv[0].item())]
    assert torch.allclose(pix, expected * a, atol=1e-5)
