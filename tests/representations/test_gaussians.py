"""Tests of the Gaussian parameter container."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pgpose.errors import ShapeError
from pgpose.representations.gaussians import (
    SH_C0,
    GaussianModel,
    quat_multiply,
    quat_to_rotmat,
    rgb_to_sh0,
    sh0_to_rgb,
)


def random_model(n: int = 50, degree: int = 1, seed: int = 0) -> GaussianModel:
    g = torch.Generator().manual_seed(seed)
    return GaussianModel(
        means=torch.randn(n, 3, generator=g),
        quats=torch.randn(n, 4, generator=g) * 3.0,
        log_scales=torch.randn(n, 3, generator=g) - 3.0,
        opacity_logits=torch.randn(n, generator=g),
        sh=torch.randn(n, (degree + 1) ** 2, 3, generator=g),
    )


def test_sh0_roundtrip_and_constant():
    rgb = torch.rand(10, 3)
    assert torch.allclose(sh0_to_rgb(rgb_to_sh0(rgb)), rgb, atol=1e-6)
    assert SH_C0 == pytest.approx(1 / (2 * math.sqrt(math.pi)))


def test_rotmat_orthonormal_and_multiply():
    q = torch.randn(20, 4, dtype=torch.float64)
    R = quat_to_rotmat(q)
    eye = torch.eye(3, dtype=torch.float64).expand(20, 3, 3)
    assert torch.allclose(R @ R.transpose(1, 2), eye, atol=1e-10)
    assert torch.allclose(torch.linalg.det(R), torch.ones(20, dtype=torch.float64))
    p = torch.randn(20, 4, dtype=torch.float64)
    assert torch.allclose(quat_to_rotmat(quat_multiply(q, p)), R @ quat_to_rotmat(p), atol=1e-10)


def test_activations_select_cat_shapes():
    m = random_model(30, degree=2)
    assert m.num == 30 and m.sh_degree == 2
    assert torch.allclose(m.scales, m.log_scales.exp())
    assert torch.all((m.opacities > 0) & (m.opacities < 1))
    assert torch.allclose(m.unit_quats.norm(dim=1), torch.ones(30))
    mask = torch.arange(30) % 3 == 0
    sub = m.select(mask)
    assert sub.num == 10 and torch.equal(sub.means, m.means[mask])
    assert m.index(torch.tensor([2, 5])).num == 2
    both = GaussianModel.cat([sub, m])
    assert both.num == 40
    with pytest.raises(ShapeError):
        GaussianModel.cat([sub, random_model(5, degree=0)])
    with pytest.raises(ShapeError):
        m.select(torch.ones(3, dtype=torch.bool))
    c = m.clone()
    c.means += 1
    assert not torch.equal(c.means, m.means)
    cov = m.covariances()
    assert torch.allclose(cov, cov.transpose(1, 2), atol=1e-6)


def test_shape_validation():
    with pytest.raises(ShapeError, match="quats"):
        GaussianModel(torch.zeros(4, 3), torch.zeros(3, 4), torch.zeros(4, 3), torch.zeros(4), torch.zeros(4, 1, 3))
    with pytest.raises(ShapeError, match="sh"):
        GaussianModel(torch.zeros(4, 3), torch.zeros(4, 4), torch.zeros(4, 3), torch.zeros(4), torch.zeros(4, 3, 3))


def test_normals_are_shortest_axis_and_differentiable():
    m = random_model(10)
    m.quats.requires_grad_(True)
    n = m.normals()
    R = m.rotations()
    k = m.log_scales.argmin(1)
    assert torch.allclose(n, R[torch.arange(10), :, k], atol=1e-6)
    n.sum().backward()
    assert m.quats.grad is not None and torch.isfinite(m.quats.grad).all()


def test_flatten():
    m = random_model(20)
    before = m.log_scales.clone()
    k = before.argmin(1)
    m.flatten_(1e-6, mask=np.ones(20, dtype=bool))
    assert torch.allclose(m.scales[torch.arange(20), k], torch.full((20,), 1e-6), rtol=1e-4)
    other = torch.ones_like(before, dtype=torch.bool)
    other[torch.arange(20), k] = False
    assert torch.equal(m.log_scales[other], before[other])


def test_align_normals_parallel_and_minimal():
    m = random_model(200, seed=1)
    target = torch.randn(200, 3)
    target = target / target.norm(dim=1, keepdim=True)
    R0 = m.rotations()
    old = m.normals()
    m.align_normals_(target)
    new = m.normals()
    assert torch.all((new * target).sum(1).abs() > 0.999)
    assert torch.allclose(m.quats.norm(dim=1), torch.ones(200), atol=1e-5)
    # Minimal: the applied rotation angle equals the angle between old axis and the target line.
    R1 = m.rotations()
    dR = R1 @ R0.transpose(1, 2)
    applied = torch.arccos(((dR.diagonal(dim1=1, dim2=2).sum(1) - 1) / 2).clamp(-1, 1))
    needed = torch.arccos((old * target).sum(1).abs().clamp(max=1.0))
    assert torch.allclose(applied, needed, atol=2e-3)
    assert torch.all(applied <= math.pi / 2 + 1e-4)
    # Already aligned Gaussians do not move.
    q = m.quats.clone()
    m.align_normals_(-target)
    assert torch.allclose(m.quats, q, atol=1e-5)


def test_align_normals_mask():
    m = random_model(10)
    q = m.quats.clone()
    mask = torch.zeros(10, dtype=torch.bool)
    mask[:3] = True
    m.align_normals_(torch.tensor([[0.0, 0.0, 1.0]]).repeat(10, 1), mask=mask)
    assert torch.equal(m.quats[3:], q[3:])
    assert torch.all(m.normals()[:3, 2].abs() > 0.999)


def test_from_points_knn_scale():
    # A regular grid with spacing h: the 3 nearest neighbours are at distance h.
    h = 0.01
    g = np.stack(np.meshgrid(*[np.arange(6) * h] * 3, indexing="ij"), -1).reshape(-1, 3)
    colors = np.full((len(g), 3), 0.25)
    m = GaussianModel.from_points(g, colors, sh_degree=2, opacity=0.1)
    assert m.num == 216 and m.sh_degree == 2
    assert torch.allclose(m.scales, torch.full((216, 3), h), rtol=1e-4)
    assert torch.allclose(m.opacities, torch.full((216,), 0.1), atol=1e-6)
    assert torch.allclose(m.colors, torch.full((216, 3), 0.25), atol=1e-6)
    assert torch.all(m.sh[:, 1:] == 0)
    assert torch.allclose(m.unit_quats, torch.tensor([1.0, 0, 0, 0]).expand(216, 4))
