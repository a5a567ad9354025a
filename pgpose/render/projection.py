"""EWA projection of 3D Gaussians and the per-Gaussian quantities every backend composites.

Shared by all backends (plain PyTorch, autograd): given the camera, each Gaussian gets a 2D mean,
the inverse of its 2D covariance ("conic"), a 3-sigma pixel bounding box, a depth for sorting,
and the feature vector that is alpha-blended per pixel (see :data:`FEATURES`).

Maths (OpenCV camera, pixel centres at integer coordinates, see :mod:`pgpose.geometry.camera`):

* ``p = R mu + t`` (camera frame); Gaussians with ``p_z <= near`` are culled.
* ``Sigma_cam = R Rq S S Rq^T R^T``; ``J = K[:2, :2] @ [[1/z, 0, -x/z^2], [0, 1/z, -y/z^2]]``
  (``x/z`` and ``y/z`` clamped to the image extent grown by 30% on each side, as 3DGS does, so
  far off-screen Gaussians do not explode); ``Sigma_2d = J Sigma_cam J^T + 0.3 I`` (low-pass).
* radius = ``ceil(3 sqrt(lambda_max(Sigma_2d)))``; a Gaussian contributes only to pixel centres
  inside the square ``|u - u_mean| <= r, |v - v_mean| <= r`` (stored as inclusive integer bounds),
  which makes tiling a pure optimisation: tiled and dense rendering agree exactly.
* plane normal ``n`` = the camera-frame axis of the smallest scale, flipped to face the camera
  (``n . p <= 0``); plane distance ``d = n . p`` (PGSR).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from pgpose.geometry.camera import PIXEL_CENTER
from pgpose.geometry.quaternion import quat_to_rotmat
from pgpose.render.checks import RasterInputs
from pgpose.render.sh import view_colors

#: Low-pass dilation (pixels^2) added to every projected covariance.
EPS_2D = 0.3
#: Channels of the blended feature vector: rgb, camera z, plane normal (3), plane distance.
FEATURES = {"rgb": slice(0, 3), "z": slice(3, 4), "normal": slice(4, 7), "distance": slice(7, 8)}
NUM_FEATURES = 8
#: Radii are capped (pixels) so integer bounds never overflow for near-degenerate Gaussians.
MAX_RADIUS = 1 << 20


@dataclass
class ProjectedGaussians:
    """Per-Gaussian screen-space quantities.

    Attributes:
        means2d: (N, 2) pixel coordinates of the projected means (differentiable).
        conics: (N, 3) ``(A, B, C)`` of the inverse 2D covariance; the Gaussian's exponent at
            offset ``(dx, dy)`` is ``-0.5 (A dx^2 + C dy^2) - B dx dy`` (differentiable).
        opacities: (N,) opacities (differentiable).
        features: (N, 8) blended channels, layout :data:`FEATURES` (differentiable).
        depths: (N,) camera-frame z of the means (differentiable).
        radii: (N,) int32 3-sigma radius in pixels, 0 for culled Gaussians.
        bounds: (N, 4) int32 inclusive pixel bounds ``(col0, col1, row0, row1)`` clipped to the
            image; empty (``col0 > col1``) for culled Gaussians.
        order: (M,) int64 indices of the visible Gaussians, sorted front to back (stable).
    """

    means2d: torch.Tensor
    conics: torch.Tensor
    opacities: torch.Tensor
    features: torch.Tensor
    depths: torch.Tensor
    radii: torch.Tensor
    bounds: torch.Tensor
    order: torch.Tensor


def project_gaussians(inp: RasterInputs) -> ProjectedGaussians:
    """Project validated inputs to screen space (see the module docstring for the maths).

    Args:
        inp: validated inputs from :func:`pgpose.render.checks.check_inputs`.

    Returns:
        The projected Gaussians; every float field is differentiable w.r.t. the Gaussian
        parameters and ``T_cam_world``.

    Shape:
        N Gaussians in, N out (culled ones keep their slot with radius 0).
    """
    K, T = inp.K, inp.T_cam_world
    rot_cw, t_cw = T[:3, :3], T[:3, 3]
    p = inp.means @ rot_cw.transpose(0, 1) + t_cw
    z = p[:, 2]
    in_front = z > inp.near
    z_safe = torch.where(in_front, z, torch.ones_like(z))
    xn, yn = p[:, 0] / z_safe, p[:, 1] / z_safe
    fx, fy, skew, cx, cy = K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2]
    means2d = torch.stack((fx * xn + skew * yn + cx, fy * yn + cy), dim=-1)

    # Perspective Jacobian at the (clamped) normalised coordinates.
    w, h = inp.width, inp.height
    with torch.no_grad():
        lim_x = ((-0.3 * w - cx) / fx, (1.3 * w - cx) / fx)
        lim_y = ((-0.3 * h - cy) / fy, (1.3 * h - cy) / fy)
    xc = torch.minimum(torch.maximum(xn, lim_x[0]), lim_x[1])
    yc = torch.minimum(torch.maximum(yn, lim_y[0]), lim_y[1])
    inv_z = 1.0 / z_safe
    rot_g = quat_to_rotmat(inp.quats)  # (N, 3, 3) local -> world
    # local -> camera, R @ Rg as one (3N x 3) @ (3 x 3) product instead of N tiny ones.
    rot_cam = (rot_g.transpose(1, 2) @ rot_cw.transpose(0, 1)).transpose(1, 2)
    m = rot_cam * inp.scales[:, None, :]  # columns: scaled axes; Sigma_cam = M M^T
    # A = J M with J = [[fx/z, s/z, -(fx xc + s yc)/z], [0, fy/z, -fy yc/z]]; Sigma_2d = A A^T.
    a0 = (fx * m[:, 0] + skew * m[:, 1] - (fx * xc + skew * yc)[:, None] * m[:, 2]) * inv_z[:, None]
    a1 = (fy * m[:, 1] - (fy * yc)[:, None] * m[:, 2]) * inv_z[:, None]
    ca = (a0 * a0).sum(-1) + EPS_2D
    cb = (a0 * a1).sum(-1)
    cc = (a1 * a1).sum(-1) + EPS_2D
    det = ca * cc - cb * cb
    conics = torch.stack((cc / det, -cb / det, ca / det), dim=-1)

    # Features blended per pixel: colour, z, plane normal facing the camera, plane distance.
    if inp.sh_degree is None:
        rgb = inp.colors
    else:
        rgb = view_colors(inp.colors, inp.means, rot_cw, t_cw, inp.sh_degree)
    shortest = inp.scales.detach().abs().argmin(dim=1)
    normal = rot_cam.gather(2, shortest[:, None, None].expand(-1, 3, 1))[..., 0]
    normal = torch.where(((normal * p).sum(-1) > 0)[:, None], -normal, normal)
    distance = (normal * p).sum(-1)
    features = torch.cat((rgb, z[:, None], normal, distance[:, None]), dim=-1)

    with torch.no_grad():
        mid = 0.5 * (ca + cc)
        lam = mid + torch.sqrt(torch.clamp(mid * mid - det, min=0.0))
        radius = torch.ceil(3.0 * torch.sqrt(lam)).clamp(max=MAX_RADIUS)
        lo_bound = torch.tensor(-1.0, dtype=p.dtype, device=p.device)
        mx, my = means2d[:, 0] - PIXEL_CENTER, means2d[:, 1] - PIXEL_CENTER
        col0 = torch.ceil(mx - radius).clamp(lo_bound, w).nan_to_num(w)
        col1 = torch.floor(mx + radius).clamp(lo_bound, w).nan_to_num(-1)
        row0 = torch.ceil(my - radius).clamp(lo_bound, h).nan_to_num(h)
        row1 = torch.floor(my + radius).clamp(lo_bound, h).nan_to_num(-1)
        bounds = torch.stack(
            (col0.clamp_min(0), col1.clamp_max(w - 1), row0.clamp_min(0), row1.clamp_max(h - 1)), dim=-1
        ).to(torch.int32)
        visible = in_front & (bounds[:, 0] <= bounds[:, 1]) & (bounds[:, 2] <= bounds[:, 3]) & (radius > 0)
        radii = torch.where(visible, radius, torch.zeros_like(radius)).to(torch.int32)
        bounds = torch.where(visible[:, None], bounds, torch.tensor([1, 0, 1, 0], dtype=torch.int32, device=p.device))
        vis_idx = torch.nonzero(visible, as_tuple=True)[0]
        order = vis_idx[torch.sort(z[vis_idx], stable=True).indices]
    return ProjectedGaussians(means2d, conics, inp.opacities, features, z, radii, bounds, order)


def tile_grid(width: int, height: int, tile_size: int) -> tuple[int, int]:
    """Number of tiles ``(columns, rows)`` covering a ``width x height`` image."""
    return math.ceil(width / tile_size), math.ceil(height / tile_size)
