"""The functional rasterizer API and the ``auto`` backend."""

from __future__ import annotations

import torch

from pgpose import registry

_INSTANCES: dict[str, object] = {}


def get_backend(name: str):
    """The (cached) rasterizer instance registered as ``name``.

    Raises:
        UnknownComponentError: ``name`` is not a registered rasterizer (the known ones are listed).
    """
    if name not in _INSTANCES:
        _INSTANCES[name] = registry.build("rasterizer", name)
    return _INSTANCES[name]


def pick_backend(device: torch.device) -> str:
    """What ``backend="auto"`` uses: ``cpu`` on CPU; ``gsplat`` on CUDA if importable, else ``torch``."""
    if device.type != "cuda":
        return "cpu"
    return "gsplat" if registry.has("rasterizer", "gsplat") else "torch"


@registry.register("rasterizer", "auto")
class AutoRasterizer:
    """Picks ``cpu`` for CPU tensors and ``gsplat`` (if installed) or ``torch`` for CUDA tensors."""

    def __call__(self, means, quats, scales, opacities, colors, K, T_cam_world, width, height, *,
                 background=None, sh_degree=None, near=0.01) -> dict[str, torch.Tensor]:
        """Render; same arguments and outputs as :func:`rasterize` (minus ``backend``)."""
        device = means.device if isinstance(means, torch.Tensor) else torch.device("cpu")
        return get_backend(pick_backend(device))(
            means, quats, scales, opacities, colors, K, T_cam_world, width, height,
            background=background, sh_degree=sh_degree, near=near,
        )


def rasterize(
    means: torch.Tensor,
    quats: torch.Tensor,
    scales: torch.Tensor,
    opacities: torch.Tensor,
    colors: torch.Tensor,
    K: torch.Tensor,
    T_cam_world: torch.Tensor,
    width: int,
    height: int,
    *,
    background: torch.Tensor | None = None,
    backend: str = "auto",
    sh_degree: int | None = None,
    near: float = 0.01,
) -> dict[str, torch.Tensor]:
    """Differentiably render 3D Gaussians with a pinhole camera.

    Pixel convention: pixel ``(i, j)`` (row, column) has its centre at image coordinates
    ``(u, v) = (j + 0.5, i + 0.5)`` (see :mod:`pgpose.geometry.camera`). Gaussians with camera
    ``z <= near`` are culled. Compositing is front to back with ``alpha = min(0.99, o G)``,
    contributions below 1/255 skipped, and termination once transmittance would drop below 1e-4.
    Gradients reach every Gaussian parameter and ``T_cam_world`` (e.g. through
    :func:`pgpose.geometry.perturb_pose`).

    Args:
        means: world-frame centres.
        quats: rotations (w, x, y, z); normalised internally.
        scales: linear (not log) standard deviations along the local axes.
        opacities: in [0, 1] ((N, 1) is accepted too).
        colors: RGB ``(N, 3)`` used as is, or SH coefficients ``(N, (d+1)^2, 3)`` (3DGS real SH;
            colour = ``max(SH(dir) + 0.5, 0)`` with ``dir`` from the camera centre to the mean).
        K: intrinsics (fx, fy, skew, principal point anywhere; last row ``0 0 1``).
        T_cam_world: world -> camera rigid transform.
        width: image width in pixels.
        height: image height in pixels.
        background: RGB behind the Gaussians; default black.
        backend: a registered ``rasterizer`` name: ``auto`` (default), ``cpu``, ``torch``, ``gsplat``.
        sh_degree: SH degree to evaluate (default: all coefficients given); only with SH colours.
        near: near-plane distance.

    Returns:
        A dict with

        * ``rgb`` (H, W, 3): blended colour ``+ T_final * background``;
        * ``alpha`` (H, W): accumulated opacity ``1 - T_final``;
        * ``depth`` (H, W): expected camera z normalised by alpha (``sum w z / alpha``), 0 where
          ``alpha <= 1e-6``;
        * ``plane_depth`` (H, W): PGSR unbiased depth ``distance / (normal . K^-1 [u v 1])``, 0
          where alpha is ~0 or the blended plane does not face the ray;
        * ``normal`` (H, W, 3): alpha-blended camera-frame plane normals (not normalised; their
          norm is ~alpha);
        * ``distance`` (H, W): alpha-blended plane distances ``d = n . mu_cam`` (<= 0);
        * ``radii`` (N,) int32: 3-sigma radius in pixels, 0 for culled Gaussians;
        * ``means2d`` (N, 2): projected means in pixels, in the autograd graph: call
          ``out["means2d"].retain_grad()`` before ``backward()`` to read view-space gradients;
        * ``depths`` (N,): camera z of every mean.

    Raises:
        ShapeError: malformed inputs (see :func:`pgpose.render.checks.check_inputs`).
        UnknownComponentError: ``backend`` is not registered.
    """
    return get_backend(backend)(
        means, quats, scales, opacities, colors, K, T_cam_world, width, height,
        background=background, sh_degree=sh_degree, near=near,
    )
