"""SE(3): exponential/logarithm maps of twists, pose inversion, point transforms and increments.

A twist ``xi = (rho, omega)`` stacks the translational part ``rho`` first and the rotational part
``omega`` second; ``se3_exp(xi) == matrix_exp([[skew(omega), rho], [0, 0]])``.
"""

from __future__ import annotations

import torch

from pgpose.errors import ShapeError
from pgpose.geometry.so3 import _angle_coefficients, skew, so3_log


def _check_pose(T: torch.Tensor, name: str) -> None:
    if T.shape[-2:] != (4, 4):
        raise ShapeError(f"{name}: expected poses of shape (..., 4, 4), got {tuple(T.shape)}")


def se3_exp(xi: torch.Tensor) -> torch.Tensor:
    """Homogeneous transforms of twists (the SE(3) exponential map), differentiable at zero.

    Args:
        xi: twists ``(rho_x, rho_y, rho_z, omega_x, omega_y, omega_z)``.

    Returns:
        4x4 rigid transforms.

    Shape:
        xi (..., 6) -> (..., 4, 4)
    """
    if xi.shape[-1] != 6:
        raise ShapeError(f"se3_exp: expected twists of shape (..., 6), got {tuple(xi.shape)}")
    rho, omega = xi[..., :3], xi[..., 3:]
    w = skew(omega)
    ww = w @ w
    a, b, c = _angle_coefficients((omega * omega).sum(-1))
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device).expand_as(w)
    rot = eye + a[..., None, None] * w + b[..., None, None] * ww
    v = eye + b[..., None, None] * w + c[..., None, None] * ww
    t = (v @ rho[..., None])[..., 0]
    top = torch.cat((rot, t[..., None]), dim=-1)
    bottom = torch.zeros(*xi.shape[:-1], 1, 4, dtype=xi.dtype, device=xi.device)
    bottom[..., 0, 3] = 1
    return torch.cat((top, bottom), dim=-2)


def se3_log(T: torch.Tensor) -> torch.Tensor:
    """Twists of rigid transforms (inverse of :func:`se3_exp` for rotation angles < pi).

    Args:
        T: 4x4 rigid transforms.

    Returns:
        Twists ``(rho, omega)``.

    Shape:
        T (..., 4, 4) -> (..., 6)
    """
    _check_pose(T, "se3_log")
    omega = so3_log(T[..., :3, :3])
    w = skew(omega)
    theta2 = (omega * omega).sum(-1)
    a, b, _ = _angle_coefficients(theta2)
    # V^-1 = I - W/2 + (1 - a / (2 b)) / theta^2 W^2, with its series near zero.
    small = theta2 < 1e-8
    t2 = torch.where(small, torch.ones_like(theta2), theta2)
    d = torch.where(small, 1.0 / 12 + theta2 / 720, (1 - a / (2 * b)) / t2)
    eye = torch.eye(3, dtype=T.dtype, device=T.device).expand_as(w)
    v_inv = eye - 0.5 * w + d[..., None, None] * (w @ w)
    rho = (v_inv @ T[..., :3, 3:])[..., 0]
    return torch.cat((rho, omega), dim=-1)


def invert_pose(T: torch.Tensor) -> torch.Tensor:
    """Inverse of rigid transforms, ``[R^T, -R^T t]``.

    Shape:
        T (..., 4, 4) -> (..., 4, 4)
    """
    _check_pose(T, "invert_pose")
    rt = T[..., :3, :3].transpose(-1, -2)
    t = -(rt @ T[..., :3, 3:])
    out = torch.cat((torch.cat((rt, t), dim=-1), T[..., 3:, :]), dim=-2)
    return out


def transform_points(T: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Apply a rigid transform to points: ``R p + t``.

    Args:
        T: one 4x4 transform.
        points: points in the source frame.

    Returns:
        Points in the target frame.

    Shape:
        T (4, 4), points (N, 3) -> (N, 3)
    """
    _check_pose(T, "transform_points")
    if points.shape[-1] != 3:
        raise ShapeError(f"transform_points: expected points of shape (N, 3), got {tuple(points.shape)}")
    return points @ T[..., :3, :3].transpose(-1, -2) + T[..., :3, 3]


def perturb_pose(T: torch.Tensor, xi: torch.Tensor) -> torch.Tensor:
    """Left-multiply a pose by the exponential of a twist: ``se3_exp(xi) @ T``.

    With ``T = T_cam_obj`` the increment is expressed in the camera frame, which is how the
    refiner parameterises its 6-DoF update (``xi = 0`` gives ``T`` back exactly).

    Shape:
        T (..., 4, 4), xi (..., 6) -> (..., 4, 4)
    """
    _check_pose(T, "perturb_pose")
    return se3_exp(xi) @ T


__all__ = ["se3_exp", "se3_log", "invert_pose", "transform_points", "perturb_pose"]
