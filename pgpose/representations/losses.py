"""Reconstruction losses of vanilla and planar Gaussian splatting (paper, Training Details).

* :func:`photometric_loss`: masked L2 between the render and the reference (``L_photo``), plus
  a silhouette term on the rendered alpha so that no Gaussian survives outside the mask;
  :func:`boundary_band` can leave the mask's boundary pixels out of all three.
* :func:`depth_normals` / :func:`normal_consistency_loss`: the normal derived from the rendered
  (unbiased, planar) depth against the rendered Gaussian normal (``L_norm``).
* :func:`coplanarity_loss`: point-to-plane residual of the Gaussians assigned to a detected
  plane, and the misalignment of their normals with the plane normal (``L_plane``); the second
  term carries the gradient into the rotation quaternions.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from pgpose.geometry import backproject_depth


def boundary_band(mask: torch.Tensor, width: int) -> torch.Tensor:
    """Weights that leave out a band of ``width`` pixels on each side of the mask's boundary.

    Args:
        mask: (H, W) mask in {0, 1}.
        width: band half-width in pixels (0: every pixel counts).

    Returns:
        (H, W) float weights: 0 for pixels within ``width`` (chessboard distance) of a pixel of
        the other label, 1 elsewhere.
    """
    m = mask.float()
    if width <= 0:
        return torch.ones_like(m)
    k = 2 * int(width) + 1
    grown = F.max_pool2d(m[None, None], k, stride=1, padding=int(width))[0, 0]
    shrunk = 1.0 - F.max_pool2d((1.0 - m)[None, None], k, stride=1, padding=int(width))[0, 0]
    return 1.0 - (grown - shrunk)


def photometric_loss(rgb: torch.Tensor, alpha: torch.Tensor, image: torch.Tensor, mask: torch.Tensor, background: torch.Tensor,
                     mask_weight: float = 1.0, weights: torch.Tensor | None = None) -> torch.Tensor:
    """``L_photo`` over the foreground plus a silhouette term.

    The reference is composited over the same ``background`` the render used, so background
    pixels penalise stray opacity; the silhouette term ``mean((alpha - mask)^2)`` does the same
    explicitly.

    Args:
        rgb: (H, W, 3) render composited over ``background``.
        alpha: (H, W) rendered opacity.
        image: (H, W, 3) reference image in [0, 1].
        mask: (H, W) reference mask in {0, 1}.
        background: (3,) background colour used by the render.
        mask_weight: weight of the silhouette term.
        weights: (H, W) per-pixel weights of all three terms (e.g. :func:`boundary_band`);
            None: every pixel counts once.

    Returns:
        Scalar loss.
    """
    target = image * mask[..., None] + background * (1.0 - mask[..., None])
    per_px = ((rgb - target) ** 2).sum(-1)
    if weights is None:
        l_fg = (per_px * mask).sum() / mask.sum().clamp_min(1.0)
        l_bg = (per_px * (1.0 - mask)).sum() / (1.0 - mask).sum().clamp_min(1.0)
        return l_fg + l_bg + mask_weight * ((alpha - mask) ** 2).mean()
    fg, bg = mask * weights, (1.0 - mask) * weights
    l_fg = (per_px * fg).sum() / fg.sum().clamp_min(1.0)
    l_bg = (per_px * bg).sum() / bg.sum().clamp_min(1.0)
    l_sil = (((alpha - mask) ** 2) * weights).sum() / weights.sum().clamp_min(1.0)
    return l_fg + l_bg + mask_weight * l_sil


def depth_normals(depth: torch.Tensor, K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Normals of a depth map from central differences of its back-projection.

    Returns:
        ``normals`` (H, W, 3) unit, camera frame, facing the camera (n_z < 0), and ``valid``
        (H, W) bool: interior pixels whose four neighbours have positive depth.
    """
    p = backproject_depth(depth, K)
    dx = torch.zeros_like(p)
    dy = torch.zeros_like(p)
    dx[:, 1:-1] = p[:, 2:] - p[:, :-2]
    dy[1:-1] = p[2:] - p[:-2]
    n = torch.linalg.cross(dx, dy, dim=-1)
    n = F.normalize(n, dim=-1, eps=1e-12)
    n = torch.where(n[..., 2:3] > 0, -n, n)
    pos = depth > 0
    valid = torch.zeros_like(pos)
    valid[1:-1, 1:-1] = pos[1:-1, 1:-1] & pos[1:-1, 2:] & pos[1:-1, :-2] & pos[2:, 1:-1] & pos[:-2, 1:-1]
    return n, valid


def normal_consistency_loss(depth: torch.Tensor, normal: torch.Tensor, alpha: torch.Tensor, mask: torch.Tensor, K: torch.Tensor, min_alpha: float = 0.5) -> torch.Tensor:
    """``L_norm = mean_p (1 - <n_depth(p), n_gauss(p)>)`` over foreground pixels.

    Args:
        depth: (H, W) rendered (planar) depth.
        normal: (H, W, 3) rendered, alpha-blended Gaussian normal (camera frame).
        alpha: (H, W) rendered opacity.
        mask: (H, W) reference mask.
        K: (3, 3) intrinsics.
        min_alpha: pixels with less rendered opacity are ignored.

    Returns:
        Scalar loss (0 when no pixel qualifies).
    """
    n_d, valid = depth_normals(depth, K)
    n_g = F.normalize(normal, dim=-1, eps=1e-12)
    sel = valid & (mask > 0.5) & (alpha > min_alpha)
    if not bool(sel.any()):
        return depth.sum() * 0.0
    return (1.0 - (n_d * n_g).sum(-1))[sel].mean()


def coplanarity_loss(means: torch.Tensor, normals: torch.Tensor, labels: torch.Tensor, plane_normals: torch.Tensor,
                     plane_centroids: torch.Tensor, scale: float, normal_weight: float = 1.0,
                     align_weights: torch.Tensor | None = None) -> torch.Tensor:
    """``L_plane``: point-to-plane residual of assigned Gaussians plus normal alignment.

    ``mean_i ((mu_i - c_P) . n_P / scale)^2 + normal_weight * mean_i (1 - |n_i . n_P|)`` over the
    Gaussians ``i`` with a plane label ``P >= 0``. Distances are divided by ``scale`` (the
    object diameter) so that the weight does not depend on the object's size. With
    ``align_weights`` the alignment's mean is weighted by them (normalised over the assigned
    Gaussians, no gradient into them), e.g. by each Gaussian's opacity x area, its share of the
    rendered surface, rather than uniformly.

    Shape:
        - means, normals: (N, 3)
        - labels: (N,) long, -1 for Gaussians on no plane
        - plane_normals, plane_centroids: (P, 3)
        - align_weights: (N,) non-negative
    """
    sel = labels >= 0
    if not bool(sel.any()):
        return means.sum() * 0.0
    lab = labels[sel]
    n_p = plane_normals[lab]
    resid = ((means[sel] - plane_centroids[lab]) * n_p).sum(-1) / scale
    align = 1.0 - (F.normalize(normals[sel], dim=-1) * n_p).sum(-1).abs()
    if align_weights is None:
        return (resid**2).mean() + normal_weight * align.mean()
    w = align_weights[sel].detach()
    w = w / w.sum().clamp_min(1e-12)
    return (resid**2).mean() + normal_weight * (w * align).sum()
