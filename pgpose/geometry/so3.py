"""SO(3): hat operator, exponential and logarithm maps (axis-angle), differentiable at zero."""

from __future__ import annotations

import torch

from pgpose.errors import ShapeError
from pgpose.geometry.quaternion import rotmat_to_quat

#: Below this squared angle the Taylor expansions are used (smooth and exact to float64 rounding).
_SMALL_ANGLE2 = 1e-8


def skew(v: torch.Tensor) -> torch.Tensor:
    """Skew-symmetric (cross-product) matrices: ``skew(a) @ b == cross(a, b)``.

    Args:
        v: 3-vectors.

    Returns:
        The matrices ``[[0, -z, y], [z, 0, -x], [-y, x, 0]]``.

    Shape:
        v (..., 3) -> (..., 3, 3)
    """
    if v.shape[-1] != 3:
        raise ShapeError(f"skew: expected vectors of shape (..., 3), got {tuple(v.shape)}")
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack((o, -z, y, z, o, -x, -y, x, o), dim=-1).reshape(*v.shape[:-1], 3, 3)


def _angle_coefficients(theta2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``sin t / t``, ``(1 - cos t) / t^2`` and ``(t - sin t) / t^3`` of ``t = sqrt(theta2)``.

    Gradients are finite everywhere: the closed forms are only evaluated away from zero.
    """
    small = theta2 < _SMALL_ANGLE2
    t2 = torch.where(small, torch.ones_like(theta2), theta2)
    t = torch.sqrt(t2)
    a = torch.where(small, 1 - theta2 / 6 + theta2 * theta2 / 120, torch.sin(t) / t)
    b = torch.where(small, 0.5 - theta2 / 24 + theta2 * theta2 / 720, (1 - torch.cos(t)) / t2)
    c = torch.where(small, 1.0 / 6 - theta2 / 120 + theta2 * theta2 / 5040, (t - torch.sin(t)) / (t2 * t))
    return a, b, c


def so3_exp(omega: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of axis-angle vectors (Rodrigues' formula).

    Args:
        omega: rotation vectors; direction = axis, norm = angle in radians.

    Returns:
        Rotation matrices ``exp(skew(omega))``.

    Shape:
        omega (..., 3) -> (..., 3, 3)
    """
    w = skew(omega)
    a, b, _ = _angle_coefficients((omega * omega).sum(-1))
    eye = torch.eye(3, dtype=omega.dtype, device=omega.device).expand_as(w)
    return eye + a[..., None, None] * w + b[..., None, None] * (w @ w)


def so3_log(rotmats: torch.Tensor) -> torch.Tensor:
    """Axis-angle vectors of rotation matrices (inverse of :func:`so3_exp` for angles < pi).

    Args:
        rotmats: rotation matrices.

    Returns:
        Rotation vectors with norm in [0, pi].

    Shape:
        rotmats (..., 3, 3) -> (..., 3)
    """
    if rotmats.shape[-2:] != (3, 3):
        raise ShapeError(f"so3_log: expected matrices of shape (..., 3, 3), got {tuple(rotmats.shape)}")
    # Via the quaternion: stable near 0 and near pi, unlike acos of the trace.
    q = rotmat_to_quat(rotmats)
    w, xyz = q[..., 0], q[..., 1:]
    s2 = (xyz * xyz).sum(-1)
    small = s2 < _SMALL_ANGLE2
    s = torch.sqrt(torch.where(small, torch.ones_like(s2), s2))
    scale = torch.where(small, 2 / w.clamp_min(1e-12) * (1 - s2 / (3 * w * w).clamp_min(1e-12)), 2 * torch.atan2(s, w) / s)
    return xyz * scale[..., None]
