"""Differentiable Gaussian rasterization: one functional API, several registered backends.

Backends (kind ``rasterizer``): ``torch`` (reference), ``cpu`` (numba, fast), ``gsplat`` (CUDA,
only when the package is installed) and ``auto``. Importing this package registers them.
"""

from pgpose.render import cpu_backend, gsplat_backend, torch_backend  # noqa: F401  (registration)
from pgpose.render.projection import FEATURES, ProjectedGaussians, project_gaussians
from pgpose.render.rasterize import AutoRasterizer, get_backend, pick_backend, rasterize
from pgpose.render.sh import eval_sh, sh_basis

__all__ = [
    "FEATURES",
    "AutoRasterizer",
    "ProjectedGaussians",
    "eval_sh",
    "get_backend",
    "pick_backend",
    "project_gaussians",
    "rasterize",
    "sh_basis",
]
