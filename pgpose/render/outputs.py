"""Turn blended feature images into the rasterizer's output dictionary (shared by all backends)."""

from __future__ import annotations

import torch

from pgpose.geometry.camera import pixel_rays
from pgpose.render.checks import RasterInputs
from pgpose.render.projection import FEATURES

#: Pixels with accumulated alpha at or below this have depth and plane depth 0.
ALPHA_EPS = 1e-6


def assemble_outputs(
    acc: torch.Tensor,
    alpha: torch.Tensor,
    inp: RasterInputs,
    radii: torch.Tensor,
    means2d: torch.Tensor,
    depths: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """Build the output dictionary of :func:`pgpose.render.rasterize`.

    Args:
        acc: alpha-blended feature channels (layout ``FEATURES``), without background.
        alpha: accumulated opacity ``1 - T_final``.
        inp: the validated inputs (for K and the background).
        radii: per-Gaussian pixel radii (0 = culled).
        means2d: projected means (kept in the graph for view-space gradients).
        depths: per-Gaussian camera z.

    Returns:
        The dictionary documented in :func:`pgpose.render.rasterize`.

    Shape:
        acc (H, W, 8), alpha (H, W), radii (N,), means2d (N, 2), depths (N,)
    """
    valid = alpha > ALPHA_EPS
    safe_alpha = torch.where(valid, alpha, torch.ones_like(alpha))
    depth = torch.where(valid, acc[..., FEATURES["z"]][..., 0] / safe_alpha, torch.zeros_like(alpha))
    normal = acc[..., FEATURES["normal"]]
    distance = acc[..., FEATURES["distance"]][..., 0]
    rays = pixel_rays(inp.K.detach(), inp.height, inp.width)
    denom = (normal * rays).sum(-1)
    plane_ok = valid & (denom < -ALPHA_EPS)
    plane_depth = torch.where(plane_ok, distance / torch.where(plane_ok, denom, -torch.ones_like(denom)),
                              torch.zeros_like(denom))
    rgb = acc[..., FEATURES["rgb"]] + (1.0 - alpha)[..., None] * inp.background
    return {
        "rgb": rgb,
        "alpha": alpha,
        "depth": depth,
        "plane_depth": plane_depth,
        "normal": normal,
        "distance": distance,
        "radii": radii,
        "means2d": means2d,
        "depths": depths,
    }
