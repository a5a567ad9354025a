"""Real spherical harmonics up to degree 3 in the 3DGS convention.

Colour of a Gaussian seen along unit direction ``d`` (camera centre -> Gaussian mean, world frame)
is ``max(sum_k Y_k(d) c_k + 0.5, 0)`` with the orthonormal real basis below (the same sign and
ordering conventions as the reference 3DGS implementation, so PLY files interoperate).
"""

from __future__ import annotations

import math

import torch

from pgpose.errors import ShapeError

_C0 = 0.5 / math.sqrt(math.pi)
_C1 = math.sqrt(3.0 / (4.0 * math.pi))
_C2 = (
    0.5 * math.sqrt(15.0 / math.pi),
    -0.5 * math.sqrt(15.0 / math.pi),
    0.25 * math.sqrt(5.0 / math.pi),
    -0.5 * math.sqrt(15.0 / math.pi),
    0.25 * math.sqrt(15.0 / math.pi),
)
_C3 = (
    -0.25 * math.sqrt(35.0 / (2.0 * math.pi)),
    0.5 * math.sqrt(105.0 / math.pi),
    -0.25 * math.sqrt(21.0 / (2.0 * math.pi)),
    0.25 * math.sqrt(7.0 / math.pi),
    -0.25 * math.sqrt(21.0 / (2.0 * math.pi)),
    0.25 * math.sqrt(105.0 / math.pi),
    -0.25 * math.sqrt(35.0 / (2.0 * math.pi)),
)


def num_sh_bases(degree: int) -> int:
    """Number of coefficients ``(degree + 1)^2`` of a degree-``degree`` expansion."""
    return (degree + 1) ** 2


def sh_basis(dirs: torch.Tensor, degree: int) -> torch.Tensor:
    """Real SH basis functions evaluated at unit directions.

    Args:
        dirs: unit vectors.
        degree: 0..3.

    Returns:
        ``Y[..., k]`` for ``k < (degree + 1)^2``.

    Shape:
        dirs (..., 3) -> (..., (degree + 1)^2)
    """
    if not 0 <= degree <= 3:
        raise ShapeError(f"sh_basis: SH degree must be in 0..3, got {degree}")
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, _C0)]
    if degree >= 1:
        out += [-_C1 * y, _C1 * z, -_C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [
            _C2[0] * x * y,
            _C2[1] * y * z,
            _C2[2] * (2 * zz - xx - yy),
            _C2[3] * x * z,
            _C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            _C3[0] * y * (3 * xx - yy),
            _C3[1] * x * y * z,
            _C3[2] * y * (4 * zz - xx - yy),
            _C3[3] * z * (2 * zz - 3 * xx - 3 * yy),
            _C3[4] * x * (4 * zz - xx - yy),
            _C3[5] * z * (xx - yy),
            _C3[6] * x * (xx - 3 * yy),
        ]
    return torch.stack(out, dim=-1)


def eval_sh(coeffs: torch.Tensor, dirs: torch.Tensor, degree: int) -> torch.Tensor:
    """RGB of SH coefficients seen along ``dirs``, as in 3DGS: ``max(SH(d) + 0.5, 0)``.

    Args:
        coeffs: SH coefficients per colour channel; only the first ``(degree + 1)^2`` are used.
        dirs: unit view directions (camera centre -> Gaussian), world frame.
        degree: SH degree to evaluate, 0..3.

    Returns:
        Non-negative colours.

    Shape:
        coeffs (N, K, 3), dirs (N, 3) -> (N, 3)
    """
    k = num_sh_bases(degree)
    if coeffs.dim() != 3 or coeffs.shape[1] < k:
        raise ShapeError(f"eval_sh: degree {degree} needs coefficients of shape (N, >={k}, 3), got {tuple(coeffs.shape)}")
    basis = sh_basis(dirs, degree)
    rgb = (basis[..., None] * coeffs[:, :k]).sum(1)
    return (rgb + 0.5).clamp_min(0.0)


def view_colors(coeffs: torch.Tensor, means: torch.Tensor, R: torch.Tensor, t: torch.Tensor, degree: int) -> torch.Tensor:
    """RGB of Gaussians at ``means`` seen from the camera of pose ``(R, t)`` (world -> camera):
    :func:`eval_sh` along the unit directions from the camera centre ``-R^T t`` to each mean.

    Shape:
        coeffs (N, K, 3), means (N, 3), R (3, 3), t (3,) -> (N, 3)
    """
    dirs = means - (-(R.transpose(0, 1) @ t))
    dirs = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return eval_sh(coeffs, dirs, degree)
