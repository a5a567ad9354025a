"""Reference rasterizer in plain PyTorch: tiled, readable, autograd backward, CPU and CUDA.

Per 16x16 tile it builds the dense (pixels x Gaussians-in-tile) matrix of alphas, in front-to-back
order, and composites with a cumulative product of transmittances. The rules every backend follows:

* ``alpha = min(0.99, o * exp(power))``; contributions with ``alpha < 1/255`` are skipped;
* only pixel centres inside a Gaussian's 3-sigma square are touched (``ProjectedGaussians.bounds``);
* early termination: the Gaussian that would bring the transmittance below ``1e-4`` is not
  blended and the pixel takes no further contribution (as in 3DGS).
"""

from __future__ import annotations

import torch

from pgpose.geometry.camera import PIXEL_CENTER
from pgpose.registry import register
from pgpose.render.checks import check_inputs
from pgpose.render.outputs import assemble_outputs
from pgpose.render.projection import NUM_FEATURES, ProjectedGaussians, project_gaussians, tile_grid

TILE_SIZE = 16
ALPHA_MAX = 0.99
ALPHA_MIN = 1.0 / 255.0
T_MIN = 1e-4


def bin_tiles(proj: ProjectedGaussians, width: int, height: int, tile_size: int = TILE_SIZE):
    """Tile lists: for every tile, the visible Gaussians touching it, front to back.

    Returns:
        ``(gaussian_ids, offsets)``: the ids of tile ``t`` are
        ``gaussian_ids[offsets[t]:offsets[t + 1]]``, in depth order.

    Shape:
        -> (P,) int64, (n_tiles + 1,) int64
    """
    ntx, nty = tile_grid(width, height, tile_size)
    b = proj.bounds[proj.order].long()
    tx0, tx1, ty0, ty1 = b[:, 0] // tile_size, b[:, 1] // tile_size, b[:, 2] // tile_size, b[:, 3] // tile_size
    nx = tx1 - tx0 + 1
    counts = nx * (ty1 - ty0 + 1)
    starts = torch.cumsum(counts, 0) - counts
    local = torch.arange(int(counts.sum()), device=b.device) - torch.repeat_interleave(starts, counts)
    nx_r = torch.repeat_interleave(nx, counts)
    tile = (torch.repeat_interleave(ty0, counts) + local // nx_r) * ntx + torch.repeat_interleave(tx0, counts) + local % nx_r
    perm = torch.sort(tile, stable=True).indices  # stable: keeps depth order within a tile
    gaussian_ids = torch.repeat_interleave(proj.order, counts)[perm]
    offsets = torch.zeros(ntx * nty + 1, dtype=torch.int64, device=b.device)
    offsets[1:] = torch.cumsum(torch.bincount(tile, minlength=ntx * nty), 0)
    return gaussian_ids, offsets


def composite_tile(px: torch.Tensor, py: torch.Tensor, ids: torch.Tensor, proj: ProjectedGaussians):
    """Blend the Gaussians ``ids`` (front to back) at pixel centres ``(px, py)``.

    Returns:
        ``(acc, alpha)``: blended features and accumulated opacity per pixel.

    Shape:
        px, py (P,), ids (G,) -> (P, 8), (P,)
    """
    m, con, f = proj.means2d[ids] - PIXEL_CENTER, proj.conics[ids], proj.features[ids]  # m in pixel-index units
    b = proj.bounds[ids].to(px.dtype)
    dx = px[:, None] - m[:, 0]
    dy = py[:, None] - m[:, 1]
    power = -0.5 * (con[:, 0] * dx * dx + con[:, 2] * dy * dy) - con[:, 1] * dx * dy
    alpha = (proj.opacities[ids] * torch.exp(power)).clamp(max=ALPHA_MAX)
    inside = (px[:, None] >= b[:, 0]) & (px[:, None] <= b[:, 1]) & (py[:, None] >= b[:, 2]) & (py[:, None] <= b[:, 3])
    alpha = torch.where(inside & (alpha >= ALPHA_MIN), alpha, torch.zeros_like(alpha))
    trans_after = torch.cumprod(1.0 - alpha, dim=1)
    trans_before = torch.cat((torch.ones_like(trans_after[:, :1]), trans_after[:, :-1]), dim=1)
    weights = torch.where(trans_after >= T_MIN, alpha * trans_before, torch.zeros_like(alpha))
    return weights @ f, weights.sum(1)


def composite(proj: ProjectedGaussians, width: int, height: int, tile_size: int = TILE_SIZE):
    """Front-to-back alpha compositing of all tiles.

    Returns:
        ``(acc, alpha)`` images: blended features (no background) and accumulated opacity.

    Shape:
        -> (H, W, 8), (H, W)
    """
    dtype, device = proj.means2d.dtype, proj.means2d.device
    ntx, _ = tile_grid(width, height, tile_size)
    gaussian_ids, offsets = bin_tiles(proj, width, height, tile_size)
    offs = offsets.tolist()
    pix_idx, values = [], []
    for tile in range(len(offs) - 1):
        if offs[tile] == offs[tile + 1]:
            continue
        x0, y0 = (tile % ntx) * tile_size, (tile // ntx) * tile_size
        ys, xs = torch.meshgrid(
            torch.arange(y0, min(y0 + tile_size, height), device=device),
            torch.arange(x0, min(x0 + tile_size, width), device=device),
            indexing="ij",
        )
        ys, xs = ys.reshape(-1), xs.reshape(-1)
        acc, alpha = composite_tile(xs.to(dtype), ys.to(dtype), gaussian_ids[offs[tile]:offs[tile + 1]], proj)
        pix_idx.append(ys * width + xs)
        values.append(torch.cat((acc, alpha[:, None]), dim=1))
    if not values:  # keep the outputs in the graph (zero gradients) when nothing is visible
        pix_idx = [torch.zeros(0, dtype=torch.int64, device=device)]
        empty = proj.opacities[:0, None] + proj.conics[:0, :1] + proj.means2d[:0, :1]
        values = [torch.cat((proj.features[:0], empty), dim=1)]
    out = torch.zeros(height * width, NUM_FEATURES + 1, dtype=dtype, device=device)
    out = out.index_put((torch.cat(pix_idx),), torch.cat(values))
    out = out.reshape(height, width, NUM_FEATURES + 1)
    return out[..., :NUM_FEATURES], out[..., NUM_FEATURES]


@register("rasterizer", "torch")
class TorchRasterizer:
    """Reference tiled rasterizer in plain PyTorch (autograd backward; CPU and CUDA)."""

    def __call__(self, means, quats, scales, opacities, colors, K, T_cam_world, width, height, *,
                 background=None, sh_degree=None, near=0.01) -> dict[str, torch.Tensor]:
        """Render; same arguments and outputs as :func:`pgpose.render.rasterize` (minus ``backend``)."""
        inp = check_inputs(means, quats, scales, opacities, colors, K, T_cam_world, width, height,
                           background, sh_degree, near, where="rasterizer 'torch'")
        proj = project_gaussians(inp)
        acc, alpha = composite(proj, inp.width, inp.height)
        return assemble_outputs(acc, alpha, inp, proj.radii, proj.means2d, proj.depths)
