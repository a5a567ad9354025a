"""Render-and-compare losses of the GS-Refiner (differentiable w.r.t. the rendering)."""

from __future__ import annotations

import cv2
import numpy as np
import torch
import torch.nn.functional as F


def silhouette_loss(alpha: torch.Tensor, mask: torch.Tensor, outside_weight: float | torch.Tensor = 1.0) -> torch.Tensor:
    """Silhouette term: squared difference of rendered alpha and (soft) mask over the mask area.

    ``sum w (a - m)^2 / sum m``: 0 when they agree, ~1 + outside_weight when they do not overlap; unlike a
    soft dice it is minimal exactly at ``a = m``, so blurred silhouette borders do not bias the
    pose (e.g. towards a smaller, farther object). ``w = m + outside_weight (1 - m)``: below 1,
    rendered opacity outside the mask costs less than mask left uncovered, as where an occluder
    hides part of the object (the visible mask lies inside the silhouette, not the reverse).
    ``outside_weight`` may be a per-pixel (H, W) map (:func:`outside_weights`).

    Shape:
        alpha (H, W), mask (H, W) -> ()
    """
    d2 = (alpha - mask) ** 2
    if isinstance(outside_weight, torch.Tensor) or outside_weight != 1.0:
        d2 = d2 * (mask + outside_weight * (1.0 - mask))
    return d2.sum() / (mask.sum() + 1.0)


def outside_weights(mask: np.ndarray, outside_weight: float, band_px: float) -> np.ndarray:
    """Per-pixel weight of rendered opacity outside a soft mask: 1 within ``band_px`` of it.

    A lower weight outside the mask lets the render cover what an occluder hides, but on the
    silhouette's own blurred border it also biases the fit towards a larger render (a nearer
    object); weighing the first ``band_px`` pixels beyond the mask like the mask keeps the
    border symmetric, and occluded parts, which reach further, still cost ``outside_weight``.

    Args:
        mask: (H, W) float mask in [0, 1].
        outside_weight: weight beyond the band.
        band_px: band width in pixels (0: no band).

    Returns:
        (H, W) float32 weights.
    """
    w = np.full(mask.shape, outside_weight, np.float32)
    if band_px > 0:
        outside = (mask <= 0.5).astype(np.uint8)
        if not outside.all():
            w[cv2.distanceTransform(outside, cv2.DIST_L2, 3) <= band_px] = 1.0
    return w


def blur(image: torch.Tensor, sigma: float = 1.0) -> torch.Tensor:
    """Separable Gaussian blur of an (H, W, C) image (zero padding), differentiable.

    Shape:
        image (H, W, C) -> (H, W, C)
    """
    r = max(1, int(round(2.5 * sigma)))
    x = torch.arange(-r, r + 1, dtype=image.dtype, device=image.device)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    k = k / k.sum()
    c = image.shape[2]
    img = image.permute(2, 0, 1)[None]
    img = F.conv2d(img, k.view(1, 1, 1, -1).expand(c, 1, 1, -1), padding=(0, r), groups=c)
    img = F.conv2d(img, k.view(1, 1, -1, 1).expand(c, 1, -1, 1), padding=(r, 0), groups=c)
    return img[0].permute(1, 2, 0)


def edge_distance_map(mask: np.ndarray) -> np.ndarray:
    """Distance of every pixel to the boundary of a soft mask, as a fraction of the image side.

    Args:
        mask: (H, W) float mask in [0, 1].

    Returns:
        (H, W) float32 distances (0 on the boundary).
    """
    m = (mask > 0.5).astype(np.uint8)
    edge = cv2.morphologyEx(m, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
    if not edge.any():
        return np.ones(m.shape, np.float32)
    dt = cv2.distanceTransform((~edge).astype(np.uint8), cv2.DIST_L2, 3)
    return (dt / float(max(m.shape))).astype(np.float32)


def edge_loss(alpha: torch.Tensor, dist: torch.Tensor) -> torch.Tensor:
    """Geometric term: mean distance of the rendered silhouette's edges to the query's edges.

    The edge strength of the rendered alpha is its gradient magnitude (forward differences);
    the loss is the edge-weighted mean of the query's boundary distance map (a chamfer
    distance that pulls the whole contour, not only overlapping parts).

    Shape:
        alpha (H, W), dist (H, W) -> ()
    """
    gx = alpha[:-1, 1:] - alpha[:-1, :-1]
    gy = alpha[1:, :-1] - alpha[:-1, :-1]
    e = torch.sqrt(gx * gx + gy * gy + 1e-8)
    return (e * dist[:-1, :-1]).sum() / (e.sum() + 1e-6)


def affine_photometric_loss(rgb: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Photometric term invariant to a per-channel gain and bias between render and query.

    For each channel the best ``target ~ a * rgb + b`` over the weighted pixels is solved in
    closed form; the loss is the unexplained fraction of the target's variance (``1 - R^2``),
    so a global lighting change between the reference and the query costs nothing.

    Shape:
        rgb (H, W, 3), target (H, W, 3), weight (H, W) -> ()
    """
    w = weight[..., None]
    sw = w.sum() + 1e-6
    mr = (w * rgb).sum((0, 1)) / sw
    mq = (w * target).sum((0, 1)) / sw
    dr, dq = rgb - mr, target - mq
    var_r = (w * dr * dr).sum((0, 1)) / sw
    var_q = (w * dq * dq).sum((0, 1)) / sw
    cov = (w * dr * dq).sum((0, 1)) / sw
    explained = cov * cov / ((var_r + 1e-4) * (var_q + 1e-4))
    return (1.0 - explained).mean()


def relit_photometric_loss(rgb: torch.Tensor, target: torch.Tensor, normal: torch.Tensor, weight: torch.Tensor,
                           ridge: float = 1e-3) -> torch.Tensor:
    """Photometric term invariant to a change of directional lighting between reference and query.

    The render's colours carry the reference frames' shading. Per channel, the query is
    explained as the render relit by a first-order shading ratio in the rendered normal
    (camera frame) plus a bias, ``target ~ rgb * (s0 + s . n) + b``: five coefficients solved in
    closed form by weighted least squares (ridge ``ridge`` times the mean diagonal). The loss is
    the unexplained fraction of the target's weighted variance. Each planar face of a
    low-texture object gets its own brightness ratio through its normal, so a new light costs
    nothing at the right pose, while a pose whose faces fall elsewhere (a near-symmetric flip
    whose silhouette matches) cannot explain where the query's shading changes.

    Shape:
        rgb (H, W, 3), target (H, W, 3), normal (H, W, 3), weight (H, W) -> ()
    """
    w = weight.reshape(-1, 1)
    sw = w.sum() + 1e-6
    n = normal.reshape(-1, 3)
    r = rgb.reshape(-1, 3)
    t = target.reshape(-1, 3)
    ones = torch.ones_like(r[:, :1])
    # (3 channels, P pixels, 5 features)
    feats = torch.stack([torch.cat((r[:, c:c + 1], r[:, c:c + 1] * n, ones), dim=1) for c in range(3)])
    wf = feats * w
    A = wf.transpose(1, 2) @ feats / sw
    b = wf.transpose(1, 2) @ t.T[..., None] / sw
    lam = ridge * A.diagonal(dim1=1, dim2=2).mean(-1).clamp_min(1e-8)
    eye = torch.eye(5, dtype=A.dtype, device=A.device)
    x = torch.linalg.solve(A + lam[:, None, None] * eye, b)
    res = t.T[..., None] - feats @ x
    mean_t = (w * t).sum(0) / sw
    var_t = (w * (t - mean_t) ** 2).sum(0) / sw
    unexplained = (w[None] * res * res).sum((1, 2)) / sw
    return (unexplained / (var_t + 1e-4)).clamp(0.0, 1.0).mean()


def reprojection_loss(T: torch.Tensor, K: torch.Tensor, pts2d: torch.Tensor, pts3d: torch.Tensor, side: float,
                      delta: float) -> torch.Tensor:
    """Keypoint term: robust reprojection error of 2D-3D matches under pose ``T``.

    Residuals are measured as a fraction of the crop side ``side`` and passed through a
    pseudo-Huber function ``delta * (sqrt(1 + (r / delta)^2) - 1)`` (quadratic below
    ``delta``, linear above, so a few wrong matches pull little); the mean is returned.

    Shape:
        T (4, 4), K (3, 3), pts2d (M, 2), pts3d (M, 3) -> ()
    """
    X = pts3d @ T[:3, :3].T + T[:3, 3]
    z = X[:, 2].clamp_min(1e-6)
    u = K[0, 0] * X[:, 0] / z + K[0, 2]
    v = K[1, 1] * X[:, 1] / z + K[1, 2]
    r2 = ((u - pts2d[:, 0]) ** 2 + (v - pts2d[:, 1]) ** 2) / (side * side)
    return (delta * (torch.sqrt(1.0 + r2 / (delta * delta)) - 1.0)).mean()
