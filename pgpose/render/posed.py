"""Posed rendering: fixed Gaussians, a differentiable camera pose, an analytic projection gradient.

The pose refiner and the hypothesis checks render one object many times with only the pose
changing. The general rasterizer recomputes every Gaussian's rotation, covariance and plane
normal each call and differentiates its projection through ~80 small autograd ops; here the
object-frame factors are computed once (:class:`PosedGaussians`) and the projection is one numba
loop forward and one backward whose only outputs are ``dL/dR`` and ``dL/dt``
(:mod:`pgpose.render._posed_kernels`). Compositing is the ``cpu`` backend's, unchanged, and the
view-dependent colour (SH) stays in PyTorch autograd, so the result equals
``rasterize(..., backend="cpu")`` up to float32 rounding, gradients with respect to the pose
included (tests compare both). Gradients reach ``T_cam_obj`` only, not the Gaussians.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from pgpose.errors import ShapeError
from pgpose.geometry.camera import PIXEL_CENTER
from pgpose.geometry.quaternion import quat_to_rotmat
from pgpose.render.checks import RasterInputs
from pgpose.render.cpu_backend import _Binning, _CompositeCPU
from pgpose.render.outputs import assemble_outputs
from pgpose.render.projection import ProjectedGaussians
from pgpose.render.sh import view_colors


def _kernels():
    from pgpose.render import _posed_kernels

    return _posed_kernels


class _PosedProjection(torch.autograd.Function):
    """``(R, t) -> (means2d, conics, z, normal, distance)`` with the analytic backward."""

    @staticmethod
    def forward(ctx, R, t, g: PosedGaussians, cam, lims, width, height, near, holder: dict):
        Rn = R.detach().to("cpu", torch.float64).numpy()
        tn = t.detach().to("cpu", torch.float64).numpy()
        out = _kernels().project_forward(Rn, tn, g.np_means, g.np_mobj, g.np_nobj, cam, lims,
                                         float(width), float(height), float(near), PIXEL_CENTER)
        means2d, conics, z, normal, distance, radii, bounds = out
        holder["radii"], holder["bounds"] = radii, bounds
        ctx.saved = (Rn, tn, g, cam, lims, float(near))
        ctx.dtype, ctx.device = R.dtype, R.device
        return tuple(torch.from_numpy(a).to(R.device, R.dtype) for a in (means2d, conics, z, normal, distance))

    @staticmethod
    def backward(ctx, g_means2d, g_conics, g_z, g_normal, g_distance):
        Rn, tn, g, cam, lims, near = ctx.saved
        n = g.np_means.shape[0]

        def arr(x, shape):
            if x is None:
                return np.zeros(shape, np.float64)
            return x.detach().to("cpu", torch.float64).contiguous().numpy()

        contrib = _kernels().project_backward(
            Rn, tn, g.np_means, g.np_mobj, g.np_nobj, cam, lims, near,
            arr(g_means2d, (n, 2)), arr(g_conics, (n, 3)), arr(g_z, (n,)), arr(g_normal, (n, 3)), arr(g_distance, (n,)),
        )
        total = torch.from_numpy(contrib.sum(axis=0))
        dR = total[:9].reshape(3, 3).to(ctx.device, ctx.dtype)
        dt = total[9:].to(ctx.device, ctx.dtype)
        return dR, dt, None, None, None, None, None, None, None


class PosedGaussians:
    """An object's Gaussians with their object-frame factors precomputed, rendered at any pose.

    Args:
        means: (N, 3) object-frame centres.
        quats: (N, 4) rotations (w, x, y, z), normalised here.
        scales: (N, 3) linear standard deviations.
        opacities: (N,) in [0, 1].
        colors: (N, 3) RGB or (N, K, 3) SH coefficients (degree from K).

    Raises:
        ShapeError: the arrays do not have the shapes above, or are not on the CPU.
    """

    def __init__(self, means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
                 colors: torch.Tensor) -> None:
        n = means.shape[0]
        for name, t, shape in (("means", means, (n, 3)), ("quats", quats, (n, 4)), ("scales", scales, (n, 3)),
                               ("opacities", opacities, (n,))):
            if tuple(t.shape) != shape or t.device.type != "cpu":
                raise ShapeError(f"PosedGaussians: {name} must be a CPU tensor of shape {shape}, got "
                                 f"{tuple(t.shape)} on {t.device}")
        if colors.shape[0] != n or colors.shape[-1] != 3 or colors.dim() not in (2, 3):
            raise ShapeError(f"PosedGaussians: colors must be (N, 3) or (N, K, 3) with N={n}, got {tuple(colors.shape)}")
        self.means = means.detach().float()
        self.opacities = opacities.detach().float()
        self.colors = colors.detach().float()
        self.sh_degree = None if colors.dim() == 2 else int(round(colors.shape[1] ** 0.5)) - 1
        with torch.no_grad():
            rot = quat_to_rotmat(quats.detach().double())
            s = scales.detach().double()
            mobj = rot * s[:, None, :]
            shortest = s.abs().argmin(dim=1)
            nobj = rot.gather(2, shortest[:, None, None].expand(-1, 3, 1))[..., 0]
        self.np_means = self.means.double().numpy().copy()
        self.np_mobj = mobj.contiguous().numpy()
        self.np_nobj = nobj.contiguous().numpy()

    def __len__(self) -> int:
        return self.means.shape[0]

    def render(self, K: torch.Tensor, T_cam_obj: torch.Tensor, width: int, height: int, *,
               background: torch.Tensor | None = None, near: float = 0.01, channels: str = "all",
               colour_grad: bool = True) -> dict[str, torch.Tensor]:
        """Render at pose ``T_cam_obj``; outputs as :func:`pgpose.render.rasterize`.

        Args:
            K: (3, 3) intrinsics (not differentiated).
            T_cam_obj: (4, 4) object -> camera pose; may require grad.
            width, height: image size.
            background: (3,) RGB behind the object, default black.
            near: near-plane distance.
            channels: ``"all"`` (every output of the rasterizer), ``"rgb"`` (only colour and
                alpha are composited, ~40 % less compositing work: what render-and-compare
                needs) or ``"rgbn"`` (colour, alpha and the alpha-blended camera-frame normal:
                what a relit photometric term needs); ``radii``, ``means2d`` and ``depths``
                come with each.
            colour_grad: whether the view-dependent colour (SH evaluated along each Gaussian's
                viewing direction) passes its gradient on to the pose. False evaluates the
                colours at the pose without it: the same image, a pose gradient from the
                geometry alone, and no SH backward (about a quarter of a refinement step's time
                at degree 1). Irrelevant for RGB colours (no view dependence).

        Returns:
            The rasterizer's output dict, in ``T_cam_obj``'s dtype.

        Raises:
            ShapeError: ``K`` or ``T_cam_obj`` has the wrong shape.
            ValueError: unknown ``channels``.
        """
        if channels not in ("all", "rgb", "rgbn"):
            raise ValueError(f"PosedGaussians.render: channels must be 'all', 'rgb' or 'rgbn', got {channels!r}")
        import numba

        if tuple(K.shape) != (3, 3) or tuple(T_cam_obj.shape) != (4, 4):
            raise ShapeError(f"PosedGaussians.render: K must be (3, 3) and T_cam_obj (4, 4), got "
                             f"{tuple(K.shape)} and {tuple(T_cam_obj.shape)}")
        dtype = T_cam_obj.dtype
        Kd = K.detach().to("cpu", torch.float64)
        fx, fy, sk, cx, cy = (float(v) for v in (Kd[0, 0], Kd[1, 1], Kd[0, 1], Kd[0, 2], Kd[1, 2]))
        cam = np.array([fx, fy, sk, cx, cy])
        lims = np.array([(-0.3 * width - cx) / fx, (1.3 * width - cx) / fx,
                         (-0.3 * height - cy) / fy, (1.3 * height - cy) / fy])
        R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
        holder: dict[str, Any] = {}
        means2d, conics, z, normal, distance = _PosedProjection.apply(R, t, self, cam, lims, width, height, near, holder)
        radii = torch.from_numpy(holder["radii"])
        bounds = torch.from_numpy(holder["bounds"])
        vis = torch.nonzero(radii > 0, as_tuple=True)[0]
        order = vis[torch.sort(z.detach()[vis], stable=True).indices]
        if self.sh_degree is None:
            rgb = self.colors.to(dtype)
        else:
            with torch.set_grad_enabled(colour_grad and torch.is_grad_enabled()):
                rgb = view_colors(self.colors.to(dtype), self.means.to(dtype), R, t, self.sh_degree)
        opac = self.opacities.to(dtype)
        if channels == "all":
            features = torch.cat((rgb, z[:, None], normal, distance[:, None]), dim=-1)
        elif channels == "rgbn":
            features = torch.cat((rgb, normal), dim=-1)
        else:
            features = rgb.contiguous()
        proj = ProjectedGaussians(means2d, conics, opac, features, z, radii, bounds, order)
        binning = _Binning(proj, int(width), int(height), numba.get_num_threads())
        acc, alpha = _CompositeCPU.apply(means2d - PIXEL_CENTER, conics, opac, features, binning)
        bg = torch.zeros(3, dtype=dtype) if background is None else torch.as_tensor(background, dtype=dtype)
        if channels == "rgb":
            return {"rgb": acc + (1.0 - alpha)[..., None] * bg, "alpha": alpha, "radii": radii, "means2d": means2d,
                    "depths": z}
        if channels == "rgbn":
            return {"rgb": acc[..., :3] + (1.0 - alpha)[..., None] * bg, "alpha": alpha, "normal": acc[..., 3:6],
                    "radii": radii, "means2d": means2d, "depths": z}
        inp = RasterInputs(self.means, torch.empty(0), torch.empty(0), opac, self.colors, self.sh_degree,
                           K.detach().to(dtype), T_cam_obj, int(width), int(height), bg, float(near))
        return assemble_outputs(acc, alpha, inp, radii, means2d, z)
