"""Unit quaternions (w, x, y, z) and rotation matrices, differentiable in both directions."""

from __future__ import annotations

import torch

from pgpose.errors import ShapeError


def quat_to_rotmat(quats: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Rotation matrices of quaternions in (w, x, y, z) order.

    The quaternions need not be unit length: they are normalised first (a zero quaternion gives a
    zero matrix instead of NaN).

    Args:
        quats: quaternions, scalar first.
        eps: floor of the norm used for normalisation.

    Returns:
        The rotation matrices.

    Shape:
        quats (..., 4) -> (..., 3, 3)
    """
    if quats.shape[-1] != 4:
        raise ShapeError(f"quat_to_rotmat: expected quaternions of shape (..., 4), got {tuple(quats.shape)}")
    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(eps)
    w, x, y, z = q.unbind(-1)
    rows = (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )
    rot = torch.stack(rows, dim=-1).reshape(*q.shape[:-1], 3, 3)
    # A zero quaternion has no rotation; return zeros rather than the identity-looking diagonal.
    valid = (quats.norm(dim=-1) > eps).to(rot.dtype)[..., None, None]
    return rot * valid


def rotmat_to_quat(rotmats: torch.Tensor) -> torch.Tensor:
    """Unit quaternions (w, x, y, z) with w >= 0 of rotation matrices.

    Uses the numerically stable branch (largest of w, x, y, z) per matrix.

    Args:
        rotmats: proper rotation matrices.

    Returns:
        Unit quaternions, scalar first, sign chosen so that w >= 0.

    Shape:
        rotmats (..., 3, 3) -> (..., 4)
    """
    if rotmats.shape[-2:] != (3, 3):
        raise ShapeError(f"rotmat_to_quat: expected matrices of shape (..., 3, 3), got {tuple(rotmats.shape)}")
    m = rotmats
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # 4 q_i^2 for each component; the largest one is divided by safely.
    sq = torch.stack(
        (1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22), dim=-1
    )
    best = sq.argmax(dim=-1, keepdim=True)
    r = torch.sqrt(sq.gather(-1, best).clamp_min(1e-12)).squeeze(-1)  # 2 |q_best|
    # Each candidate quaternion scaled by 4 q_best (rows: best = w, x, y, z).
    cands = torch.stack(
        (
            torch.stack((r * r, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]), -1),
            torch.stack((m[..., 2, 1] - m[..., 1, 2], r * r, m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]), -1),
            torch.stack((m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], r * r, m[..., 1, 2] + m[..., 2, 1]), -1),
            torch.stack((m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], r * r), -1),
        ),
        dim=-2,
    )
    q = cands.gather(-2, best[..., None].expand(*best.shape[:-1], 1, 4)).squeeze(-2) / (2 * r[..., None])
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)
