"""SO(3)/SE(3) maps against matrix_exp, round trips and gradients (including at zero)."""

from __future__ import annotations

import pytest
import torch

from pgpose.errors import ShapeError
from pgpose.geometry import (
    invert_pose,
    perturb_pose,
    se3_exp,
    se3_log,
    skew,
    so3_exp,
    so3_log,
    transform_points,
)


def _hat(xi):
    out = torch.zeros(*xi.shape[:-1], 4, 4, dtype=xi.dtype)
    out[..., :3, :3] = skew(xi[..., 3:])
    out[..., :3, 3] = xi[..., :3]
    return out


@pytest.mark.parametrize("scale", [0.0, 1e-6, 1e-3, 0.5, 2.5])
def test_se3_exp_matches_matrix_exp(scale):
    xi = torch.randn(16, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * scale
    assert torch.allclose(se3_exp(xi), torch.linalg.matrix_exp(_hat(xi)), atol=1e-12)
    assert torch.allclose(so3_exp(xi[:, 3:]), se3_exp(xi)[:, :3, :3], atol=1e-12)


@pytest.mark.parametrize("scale", [1e-7, 1e-3, 0.5, 2.5])
def test_logs_invert_exps(scale):
    xi = torch.randn(16, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * scale
    angle = xi[:, 3:].norm(dim=-1, keepdim=True)
    xi[:, 3:] *= torch.clamp(3.0 / angle.clamp_min(1e-300), max=1.0)  # log is the inverse for angles < pi
    assert torch.allclose(se3_log(se3_exp(xi)), xi, atol=1e-9)
    assert torch.allclose(so3_log(so3_exp(xi[:, 3:])), xi[:, 3:], atol=1e-9)


@pytest.mark.parametrize("at_zero", [True, False])
def test_se3_exp_gradcheck(at_zero):
    xi = torch.zeros(6, dtype=torch.float64) if at_zero else torch.tensor([0.3, -0.2, 0.1, 0.4, -0.7, 0.2], dtype=torch.float64)
    assert torch.autograd.gradcheck(se3_exp, (xi.requires_grad_(),))


def test_pose_helpers():
    T = se3_exp(torch.tensor([0.3, -0.2, 0.5, 0.4, -0.7, 0.2], dtype=torch.float64))
    assert torch.allclose(invert_pose(T) @ T, torch.eye(4, dtype=torch.float64), atol=1e-12)
    p = torch.randn(5, 3, dtype=torch.float64)
    assert torch.allclose(transform_points(invert_pose(T), transform_points(T, p)), p, atol=1e-12)
    assert torch.equal(perturb_pose(T, torch.zeros(6, dtype=torch.float64)), T)
    with pytest.raises(ShapeError, match=r"\(\.\.\., 6\)"):
        se3_exp(torch.zeros(5))
