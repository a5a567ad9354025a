"""Quaternion <-> rotation matrix conversions."""

from __future__ import annotations

import torch

from pgpose.geometry import quat_to_rotmat, rotmat_to_quat, so3_exp


def test_quat_to_rotmat_is_rotation_and_scale_invariant():
    q = torch.randn(64, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    R = quat_to_rotmat(q)
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(64, 3, 3), atol=1e-12)
    assert torch.allclose(torch.linalg.det(R), torch.ones(64, dtype=torch.float64))
    assert torch.allclose(quat_to_rotmat(3.7 * q), R, atol=1e-12)


def test_quat_matches_axis_angle():
    axis_angle = torch.tensor([0.3, -0.5, 0.8], dtype=torch.float64)
    angle = axis_angle.norm()
    q = torch.cat((torch.cos(angle / 2)[None], torch.sin(angle / 2) * axis_angle / angle))
    assert torch.allclose(quat_to_rotmat(q), so3_exp(axis_angle), atol=1e-12)


def test_round_trip_including_half_turns():
    q = torch.randn(64, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    q = torch.cat((q, torch.tensor([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0]], dtype=torch.float64)))
    q = q / q.norm(dim=-1, keepdim=True)
    back = rotmat_to_quat(quat_to_rotmat(q))
    assert torch.allclose(quat_to_rotmat(back), quat_to_rotmat(q), atol=1e-12)
    assert (back[:, 0] >= 0).all()


def test_zero_quaternion_gives_finite_values_and_gradients():
    q = torch.zeros(2, 4, requires_grad=True)
    R = quat_to_rotmat(q)
    R.sum().backward()
    assert torch.isfinite(R).all() and torch.isfinite(q.grad).all()


def test_quat_to_rotmat_gradcheck():
    q = torch.randn(3, 4, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(quat_to_rotmat, (q,))
