"""Validation of rasterizer inputs at the public entry points (clear :class:`ShapeError` messages)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from pgpose.errors import ShapeError


@dataclass
class RasterInputs:
    """Validated, normalised rasterizer inputs.

    Attributes:
        means: (N, 3) world-frame centres.
        quats: (N, 4) rotations, (w, x, y, z), not necessarily unit.
        scales: (N, 3) linear standard deviations along the local axes.
        opacities: (N,) in [0, 1].
        colors: (N, 3) RGB, or (N, K, 3) SH coefficients.
        sh_degree: SH degree to evaluate, or None when ``colors`` is RGB.
        K: (3, 3) intrinsics.
        T_cam_world: (4, 4) world -> camera transform.
        width: image width in pixels.
        height: image height in pixels.
        background: (3,) background colour.
        near: near-plane distance (camera z) below which Gaussians are culled.
    """

    means: torch.Tensor
    quats: torch.Tensor
    scales: torch.Tensor
    opacities: torch.Tensor
    colors: torch.Tensor
    sh_degree: int | None
    K: torch.Tensor
    T_cam_world: torch.Tensor
    width: int
    height: int
    background: torch.Tensor
    near: float


def _shape(name: str, t: torch.Tensor, expected: tuple, where: str) -> None:
    ok = t.dim() == len(expected) and all(e is None or s == e for s, e in zip(t.shape, expected, strict=False))
    if not ok:
        exp = "(" + ", ".join("N" if e is None else str(e) for e in expected) + ")"
        raise ShapeError(f"{where}: {name} must have shape {exp}, got {tuple(t.shape)}")


def check_inputs(
    means, quats, scales, opacities, colors, K, T_cam_world, width, height, background, sh_degree, near,
    *, where: str = "rasterize",
) -> RasterInputs:
    """Check shapes/devices/dtypes of rasterizer inputs and resolve the SH degree and background.

    Raises:
        ShapeError: a tensor has the wrong shape, device or dtype, the image size is not positive,
            or ``sh_degree`` needs more coefficients than ``colors`` has.
    """
    tensors = {"means": means, "quats": quats, "scales": scales, "opacities": opacities, "colors": colors,
               "K": K, "T_cam_world": T_cam_world}
    for name, t in tensors.items():
        if not isinstance(t, torch.Tensor):
            raise ShapeError(f"{where}: {name} must be a torch.Tensor, got {type(t).__name__}")
        if not t.is_floating_point():
            raise ShapeError(f"{where}: {name} must be a floating-point tensor, got {t.dtype}")
    dtype, device = means.dtype, means.device
    for name, t in tensors.items():
        if t.device != device or t.dtype != dtype:
            raise ShapeError(
                f"{where}: all tensors must share means' dtype/device ({dtype}, {device}); {name} is ({t.dtype}, {t.device})"
            )
    _shape("means", means, (None, 3), where)
    n = means.shape[0]
    _shape("quats", quats, (n, 4), where)
    _shape("scales", scales, (n, 3), where)
    if opacities.dim() == 2 and opacities.shape[1] == 1:
        opacities = opacities[:, 0]
    _shape("opacities", opacities, (n,), where)
    _shape("K", K, (3, 3), where)
    _shape("T_cam_world", T_cam_world, (4, 4), where)
    if colors.dim() == 2:
        _shape("colors", colors, (n, 3), where)
        if sh_degree is not None:
            raise ShapeError(f"{where}: sh_degree={sh_degree} given but colors has shape {tuple(colors.shape)} (RGB, not SH (N, K, 3))")
    elif colors.dim() == 3:
        _shape("colors", colors, (n, None, 3), where)
        k = colors.shape[1]
        available = math.isqrt(k) - 1
        if (available + 1) ** 2 != k or available > 3:
            raise ShapeError(f"{where}: SH colors need (N, (d+1)^2, 3) with d in 0..3 (K in 1, 4, 9, 16), got K={k}")
        if sh_degree is None:
            sh_degree = available
        elif not 0 <= sh_degree <= available:
            raise ShapeError(f"{where}: sh_degree={sh_degree} needs {(sh_degree + 1) ** 2} coefficients, colors has {k}")
    else:
        raise ShapeError(f"{where}: colors must be (N, 3) RGB or (N, K, 3) SH, got {tuple(colors.shape)}")
    if int(width) != width or int(height) != height or width <= 0 or height <= 0:
        raise ShapeError(f"{where}: width and height must be positive integers, got {width}x{height}")
    if not near > 0:
        raise ShapeError(f"{where}: near must be > 0, got {near}")
    if background is None:
        background = torch.zeros(3, dtype=dtype, device=device)
    else:
        background = torch.as_tensor(background, dtype=dtype, device=device)
        if background.shape != (3,):
            raise ShapeError(f"{where}: background must have shape (3,), got {tuple(background.shape)}")
    return RasterInputs(means, quats, scales, opacities, colors, sh_degree, K, T_cam_world,
                        int(width), int(height), background, float(near))
