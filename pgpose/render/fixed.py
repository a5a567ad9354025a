"""Rendering a fixed object at small sizes: what the pose refiner and hypothesis checks share."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from pgpose.render.posed import PosedGaussians
from pgpose.render.rasterize import pick_backend, rasterize
from pgpose.render.sh import view_colors


class FixedGaussians:
    """An object's opaque-enough Gaussians, detached and ready to render at any pose.

    Args:
        gaussians: a :class:`~pgpose.representations.gaussians.GaussianModel`.
        min_opacity: Gaussians with lower opacity are left out.
        device: torch device of the kept tensors.
        posed: on the CPU with the ``cpu`` (or ``auto``) backend, render through
            :class:`~pgpose.render.posed.PosedGaussians` (object-frame factors precomputed, analytic
            pose gradient of the projection); same images and pose gradients as the general
            rasterizer up to float32 rounding. Gaussians get no gradients either way.
    """

    def __init__(self, gaussians: Any, min_opacity: float = 0.02, device: str | torch.device = "cpu",
                 posed: bool = True) -> None:
        g = gaussians.detach()
        keep = g.opacities > min_opacity
        dev = torch.device(device)
        self.means = g.means[keep].float().to(dev)
        self.quats = g.quats[keep].float().to(dev)
        self.scales = g.scales[keep].float().to(dev)
        self.opacities = g.opacities[keep].float().to(dev)
        self.colors = g.sh[keep].float().to(dev)
        self._posed = PosedGaussians(self.means, self.quats, self.scales, self.opacities, self.colors) \
            if posed and dev.type == "cpu" else None

    def render(self, K: torch.Tensor, T: torch.Tensor, size: tuple[int, int], backend: str = "auto",
               channels: str = "all", colour_grad: bool = True) -> dict[str, torch.Tensor]:
        """:func:`pgpose.render.rasterize` of the object at pose ``T``; ``size`` is ``(width, height)``.

        ``channels="rgb"`` lets the posed path composite colour and alpha only (the other
        backends return every output regardless). ``colour_grad=False``: the view-dependent
        colour is evaluated at ``T`` without passing a gradient on to it (see
        :meth:`PosedGaussians.render`).
        """
        if self._posed is not None and (backend == "cpu" or (backend == "auto" and pick_backend(T.device) == "cpu")):
            return self._posed.render(K, T, size[0], size[1], channels=channels, colour_grad=colour_grad)
        colors = self.colors
        if not colour_grad and colors.dim() == 3:
            with torch.no_grad():
                Td = T.detach().to(colors.dtype)
                colors = view_colors(colors, self.means, Td[:3, :3], Td[:3, 3], int(round(colors.shape[1] ** 0.5)) - 1)
        return rasterize(self.means, self.quats, self.scales, self.opacities, colors, K, T, size[0], size[1],
                         backend=backend)


def fit_longer_side(K: np.ndarray, height: int, width: int, side: int) -> tuple[np.ndarray, tuple[int, int]]:
    """Intrinsics and ``(width, height)`` of an image resized so its longer side is ``side`` px.

    Shape:
        K (3, 3) -> (3, 3)
    """
    s = side / max(height, width)
    sw, sh = max(1, round(width * s)), max(1, round(height * s))
    Ks = np.asarray(K, np.float64).copy()
    Ks[0] *= sw / width
    Ks[1] *= sh / height
    return Ks, (sw, sh)
