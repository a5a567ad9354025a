"""Fast CPU rasterizer: hand-written, multi-threaded forward and backward compositing (numba).

Design decisions:

* **What is hand-written.** Only compositing (>90% of the reference's time) is a kernel; the
  projection (EWA, SH, plane normals) is shared with the reference and stays in PyTorch autograd.
  The kernels take ``means2d, conics, opacities, features`` and return the blended feature image
  and the final transmittance, wrapped in one ``torch.autograd.Function``; gradients w.r.t. the
  Gaussians and the camera pose then flow exactly through PyTorch's projection graph.
* **Why numba.** ``@njit(parallel=True, cache=True, fastmath=False)`` gives compiled, threaded
  loops with no compiler at install time (LLVM ships in the wheel) and caches the machine code
  next to the module, so only the very first call pays the few-second compile. ``fastmath`` is
  off so the float32 arithmetic matches the reference's operation order (same alpha tests).
  A C++/OpenMP extension would need a toolchain at install; a Triton CPU path does not exist.
* **Loop order: Gaussian-outer per tile.** A tile keeps its 256 pixels' state (transmittance,
  accumulators, done flags) in small local arrays; each Gaussian of the tile's depth-sorted list
  visits only the pixels of its 3-sigma square clipped to the tile. Typical splats cover a few to
  tens of pixels, so this skips most of the 256 (Gaussian, pixel) pairs a pixel-outer loop would
  test, and the square test is free (loop bounds). Within the square, each row is further cut
  to the exact span where ``o * exp(power) >= 1/255`` can hold (a quadratic in ``dx``, widened by
  one pixel): thin, slanted splats skip most of their square, and since only pixels that would
  fail the alpha test are skipped, results are identical. A tile stops once all pixels terminated.
* **Compact lists.** Binning is one counting pass plus one fill pass over the front-to-back
  ``order`` (so lists come out depth-sorted without sorting pairs), int32 ids, int64 offsets.
* **What the backward needs.** Only the final transmittance and the index (one past) of the last
  blended Gaussian per pixel, plus the forward output itself. The backward re-walks each tile
  front to back recomputing alphas and transmittance (multiplications, no divisions), and uses
  the forward output for the "everything behind" term, so per pixel it carries two scalars
  (transmittance and ``sum_j w_j g.f_j``) in float64 instead of one accumulator per channel.
* **No atomics, deterministic.** Gradients are written per tile-list entry (each entry is owned
  by one tile, hence one thread), then summed per Gaussian with one ``index_add_``.
* **Load balance.** Tiles are sorted by list length and dealt round-robin to one chunk per
  thread (``prange`` over chunks), so the heavy centre tiles of an object are spread evenly.
* **Memory.** Beyond inputs/outputs: the pair list (4 B/pair), per-pixel ``T`` and ``last``
  (8 B/pixel), and the per-pair gradient buffer (4 * (6 + 8) B/pair) during backward; nothing of
  size pixels x Gaussians is ever materialised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pgpose.config import cfg_field
from pgpose.geometry.camera import PIXEL_CENTER
from pgpose.registry import register
from pgpose.render.checks import check_inputs
from pgpose.render.outputs import assemble_outputs
from pgpose.render.projection import ProjectedGaussians, project_gaussians, tile_grid
from pgpose.render.torch_backend import TILE_SIZE


def _kernels():
    """The numba module, imported on first use so ``import pgpose.render`` stays light."""
    from pgpose.render import _cpu_kernels

    return _cpu_kernels


def _np32(t: torch.Tensor) -> np.ndarray:
    return t.detach().to(device="cpu", dtype=torch.float32).contiguous().numpy()


class _Binning:
    """Tile lists and a thread schedule for one image."""

    def __init__(self, proj: ProjectedGaussians, width: int, height: int, n_chunks: int):
        k = _kernels()
        self.ntx, nty = tile_grid(width, height, TILE_SIZE)
        self.bounds = proj.bounds.cpu().numpy()
        order = proj.order.cpu().numpy()
        self.ids, self.offsets = k.bin_tiles(order, self.bounds, self.ntx, nty, TILE_SIZE)
        # Longest tile lists first, dealt round-robin to the chunks (one chunk per thread).
        self.schedule = np.argsort(-np.diff(self.offsets), kind="stable").astype(np.int64)
        self.n_chunks = max(1, min(n_chunks, len(self.schedule)))
        self.width, self.height = width, height

    def args(self):
        return (self.bounds, self.ids, self.offsets, self.schedule, self.n_chunks,
                self.width, self.height, TILE_SIZE, self.ntx)


class _CompositeCPU(torch.autograd.Function):
    """Differentiable compositing of projected Gaussians with the numba kernels."""

    @staticmethod
    def forward(ctx, means2d, conics, opacities, features, binning: _Binning):
        arrays = (_np32(means2d), _np32(conics), _np32(opacities), _np32(features))
        acc, trans, last = _kernels().composite_forward(*arrays, *binning.args())
        ctx.arrays, ctx.binning = arrays, binning
        ctx.acc, ctx.trans, ctx.last = acc, trans, last
        ctx.n, ctx.dtype = means2d.shape[0], means2d.dtype
        acc_t = torch.from_numpy(acc).to(means2d.device, means2d.dtype)
        alpha_t = 1.0 - torch.from_numpy(trans).to(means2d.device, means2d.dtype)
        return acc_t, alpha_t

    @staticmethod
    def backward(ctx, grad_acc, grad_alpha):
        b = ctx.binning
        pair = _kernels().composite_backward(
            *ctx.arrays, *b.args(), ctx.acc, ctx.trans, ctx.last, _np32(grad_acc), _np32(grad_alpha)
        )
        grads = torch.zeros(ctx.n, pair.shape[1], dtype=torch.float32)
        grads.index_add_(0, torch.from_numpy(b.ids).long(), torch.from_numpy(pair))
        grads = grads.to(grad_acc.device, ctx.dtype)
        return grads[:, 0:2], grads[:, 2:5], grads[:, 5], grads[:, 6:], None


@dataclass
class CpuRasterizerConfig:
    """Options of the fast CPU rasterizer."""

    num_threads: int = cfg_field(0, "numba threads for compositing (0 = numba's current setting)")


@register("rasterizer", "cpu", config=CpuRasterizerConfig)
class CpuRasterizer:
    """Fast CPU rasterizer: numba forward/backward compositing over tiles, multi-threaded."""

    def __init__(self, cfg: CpuRasterizerConfig | None = None):
        self.cfg = cfg or CpuRasterizerConfig()

    def __call__(self, means, quats, scales, opacities, colors, K, T_cam_world, width, height, *,
                 background=None, sh_degree=None, near=0.01) -> dict[str, torch.Tensor]:
        """Render; same arguments and outputs as :func:`pgpose.render.rasterize` (minus ``backend``).

        Compositing runs in float32 whatever the input dtype; outputs have the input dtype.
        """
        import numba

        inp = check_inputs(means, quats, scales, opacities, colors, K, T_cam_world, width, height,
                           background, sh_degree, near, where="rasterizer 'cpu'")
        if self.cfg.num_threads > 0:
            numba.set_num_threads(self.cfg.num_threads)
        proj = project_gaussians(inp)
        binning = _Binning(proj, inp.width, inp.height, numba.get_num_threads())
        # the kernels measure offsets from integer pixel indices
        acc, alpha = _CompositeCPU.apply(proj.means2d - PIXEL_CENTER, proj.conics, proj.opacities, proj.features, binning)
        return assemble_outputs(acc, alpha, inp, proj.radii, proj.means2d, proj.depths)
