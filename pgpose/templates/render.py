"""Rendering RGB-D templates of an object from its Gaussians."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pgpose.config import cfg_field
from pgpose.errors import ConfigError
from pgpose.render import rasterize
from pgpose.representations.base import Progress
from pgpose.representations.gaussians import GaussianModel
from pgpose.templates.templates import TemplateSet
from pgpose.templates.viewpoints import hemisphere_directions, look_at


@dataclass
class TemplatesConfig:
    """The ``templates`` build stage: RGB-D views of the Gaussians spread over the sphere."""

    count: int = cfg_field(96, "number of template viewpoints (Fibonacci sphere)")
    size: int = cfg_field(128, "side of the square templates in pixels")
    distance_scale: float = cfg_field(1.0, "camera distance as a multiple of the reference cameras' median distance")
    fill: float = cfg_field(0.85, "projected object diameter as a fraction of the template side")
    hemisphere: str = cfg_field(
        "both", "both: whole sphere; upper/lower: only the half towards/away from the mean reference view direction"
    )

    def check(self) -> None:
        """Raise :class:`ConfigError` for out-of-range values."""
        if self.count < 1 or self.size < 8:
            raise ConfigError(f"templates: need count >= 1 and size >= 8, got count={self.count}, size={self.size}")
        if not (0.0 < self.fill <= 2.0 and self.distance_scale > 0.0):
            raise ConfigError(f"templates: need 0 < fill <= 2 and distance_scale > 0, got {self.fill}, {self.distance_scale}")


@torch.no_grad()
def render_templates(
    gaussians: GaussianModel,
    center: np.ndarray,
    distance: float,
    diameter: float,
    cfg: TemplatesConfig | None = None,
    *,
    up: np.ndarray | None = None,
    backend: str = "auto",
    progress: Progress | None = None,
) -> TemplateSet:
    """Render ``cfg.count`` templates looking at ``center`` from directions over the sphere.

    Each camera sits at ``center + distance * dir`` and looks at ``center`` with the object's
    +z axis up in the image (no in-plane rotation variants); its focal length makes the
    object's diameter span ``cfg.fill`` of the side, the principal point is the image centre.

    Args:
        gaussians: the object's Gaussians (object frame, metres).
        center: object-frame point the cameras look at (e.g. the box centre).
        distance: camera distance from ``center`` in metres.
        diameter: object diameter in metres.
        cfg: template settings.
        up: the direction that splits the sphere for ``cfg.hemisphere`` other than ``both``.
        backend: rasterizer backend.
        progress: ``(stage, step, total, logs)`` callback, called as stage ``templates``.

    Returns:
        The templates.

    Shape:
        center (3,), up (3,)
    """
    cfg = cfg or TemplatesConfig()
    cfg.check()
    if not (distance > 0 and diameter > 0):
        raise ConfigError(f"render_templates: distance and diameter must be positive, got {distance}, {diameter}")
    center = np.asarray(center, dtype=np.float64).reshape(3)
    s = cfg.size
    dist = float(distance)
    f = cfg.fill * s * dist / float(diameter)
    K = np.array([[f, 0.0, s / 2.0], [0.0, f, s / 2.0], [0.0, 0.0, 1.0]])
    dirs = hemisphere_directions(cfg.count, cfg.hemisphere, up)
    g = gaussians.detach()
    means, quats, scales, opac, sh = g.means.float(), g.quats.float(), g.scales.float(), g.opacities.float(), g.sh.float()
    Ks, Ts, rgbs, alphas, depths, normals = [], [], [], [], [], []
    for i, d in enumerate(dirs):
        T = look_at(center + dist * d, center, np.array([0.0, 0.0, 1.0]))
        out = rasterize(means, quats, scales, opac, sh, torch.from_numpy(K).float(), torch.from_numpy(T).float(), s, s,
                        backend=backend)
        alpha = out["alpha"].numpy().astype(np.float32)
        depth = out["plane_depth"].numpy()
        depth = np.where(depth > 0, depth, out["depth"].numpy()).astype(np.float32)
        depth[alpha <= 1e-3] = 0.0
        n = out["normal"].numpy()
        n = n / np.clip(np.linalg.norm(n, axis=-1, keepdims=True), 1e-6, None)
        Ks.append(K)
        Ts.append(T)
        rgbs.append(np.clip(out["rgb"].numpy() * 255.0 + 0.5, 0, 255).astype(np.uint8))
        alphas.append(alpha)
        depths.append(depth)
        normals.append(np.where(alpha[..., None] > 1e-3, n, 0.0).astype(np.float32))
        if progress:
            progress("templates", i + 1, len(dirs), {})
    return TemplateSet(np.stack(Ks), np.stack(Ts), np.stack(rgbs), np.stack(alphas), np.stack(depths), np.stack(normals),
                       center, dist)
