"""Optional CUDA backend on top of gsplat's ``rasterization`` (registered only if gsplat imports).

gsplat projects and composites on the GPU; pgpose only supplies the blended channels as an
8-channel "colour" (RGB from our SH evaluation, camera z, plane normal, plane distance) so the
outputs mean exactly what they mean for the other backends. gsplat puts pixel centres at
``j + 0.5``; the principal point is shifted by +0.5 px before the call so pixel ``(i, j)`` samples
image coordinate ``(j, i)`` as everywhere else in pgpose. Differences from the reference: gsplat
truncates each splat to the tiles it overlaps rather than to its exact 3-sigma square.
"""

from __future__ import annotations

import torch

from pgpose.errors import ShapeError
from pgpose.geometry.camera import PIXEL_CENTER
from pgpose.registry import register
from pgpose.render.checks import check_inputs
from pgpose.render.outputs import assemble_outputs
from pgpose.render.projection import EPS_2D, project_gaussians

try:  # optional dependency: a missing or broken install just leaves the backend unregistered
    import gsplat
except Exception:  # noqa: BLE001
    gsplat = None

#: Whether the optional ``gsplat`` package could be imported.
GSPLAT_AVAILABLE = gsplat is not None


class GsplatRasterizer:
    """CUDA rasterizer delegating to ``gsplat.rasterization`` (needs the gsplat package)."""

    def __call__(self, means, quats, scales, opacities, colors, K, T_cam_world, width, height, *,
                 background=None, sh_degree=None, near=0.01) -> dict[str, torch.Tensor]:
        """Render; same arguments and outputs as :func:`pgpose.render.rasterize` (minus ``backend``).

        The output also holds ``gsplat_meta`` (gsplat's meta dict). To read view-space positional
        gradients call ``out["gsplat_meta"]["means2d"].retain_grad()`` before ``backward()``
        (shape (1, N, 2)); ``out["means2d"]`` is its (N, 2) view.
        """
        inp = check_inputs(means, quats, scales, opacities, colors, K, T_cam_world, width, height,
                           background, sh_degree, near, where="rasterizer 'gsplat'")
        if not inp.means.is_cuda:
            raise ShapeError("rasterizer 'gsplat': needs CUDA tensors; use backend 'cpu' or 'torch' on CPU")
        proj = project_gaussians(inp)  # only the per-Gaussian features are used
        shift = torch.zeros_like(inp.K)
        shift[0, 2] = shift[1, 2] = 0.5 - PIXEL_CENTER
        render, alphas, meta = gsplat.rasterization(
            means=inp.means,
            quats=inp.quats,
            scales=inp.scales,
            opacities=inp.opacities,
            colors=proj.features,
            viewmats=inp.T_cam_world[None],
            Ks=(inp.K + shift)[None],
            width=inp.width,
            height=inp.height,
            near_plane=inp.near,
            eps2d=EPS_2D,
            sh_degree=None,
            packed=False,
            tile_size=16,
            render_mode="RGB",
            rasterize_mode="classic",
        )
        radii = meta["radii"][0]
        if radii.dim() == 2:  # gsplat >= 1.5 reports per-axis radii
            radii = radii.max(dim=-1).values
        out = assemble_outputs(render[0], alphas[0, ..., 0], inp, radii.to(torch.int32), meta["means2d"][0], proj.depths)
        out["gsplat_meta"] = meta
        return out


if GSPLAT_AVAILABLE:
    register("rasterizer", "gsplat")(GsplatRasterizer)
