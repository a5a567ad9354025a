"""Training losses of CorrNet: mask BCE + dice, and a Laplace likelihood of the coordinates,
minimised over the object's symmetries for symmetric objects."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from pgpose.correspondences.learned.symmetry import normalised_rotations, symmetric_targets


def mask_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy plus soft dice.

    Shape:
        logits (B, H, W), target (B, H, W) in {0, 1} -> scalar
    """
    bce = F.binary_cross_entropy_with_logits(logits, target)
    p = torch.sigmoid(logits)
    inter = (p * target).sum((1, 2))
    dice = 1 - (2 * inter + 1) / (p.sum((1, 2)) + target.sum((1, 2)) + 1)
    return bce + dice.mean()


def coord_loss(pred: torch.Tensor, log_scale: torch.Tensor, target: torch.Tensor, valid: torch.Tensor,
               rotations: torch.Tensor | None = None, scale: torch.Tensor | None = None,
               choose_stride: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    """L1 error of normalised coordinates on visible object pixels, plus a confidence term.

    Per pixel: ``|pred - target|_1 + 0.1 * (e * exp(-s) + s)`` where ``e`` is the *detached*
    L1 error and ``s`` the predicted log-scale, so ``s`` learns the expected error (Laplace
    likelihood) without damping the coordinate gradient. For a
    symmetric object, the target of each image is the symmetric equivalent (one of
    ``rotations`` about the axis) with the smallest mean L1 error, so any coordinate frame
    consistent with the symmetry costs the same. The equivalent is chosen on every
    ``choose_stride``-th pixel in each direction (the errors of all ``S`` equivalents are the
    loss's costliest part; the choice hardly depends on the subsampling), the loss then taken on
    every pixel.

    Args:
        pred: predicted coordinates.
        log_scale: predicted log-scale ``s``.
        target: target coordinates.
        valid: visible-object weights in {0, 1}.
        rotations: (S, 3, 3) rotations about the symmetry axis, or None (asymmetric object).
        scale: (3,) per-axis normalisation of the coordinates (needed with ``rotations``).
        choose_stride: pixel stride of the symmetric equivalent's choice (1: every pixel).

    Returns:
        ``(loss, l1)``: the scalar loss and the mean L1 error per visible pixel (detached).

    Shape:
        pred (B, 3, H, W), log_scale (B, H, W), target (B, 3, H, W), valid (B, H, W)
    """
    n = valid.sum((1, 2)).clamp_min(1.0)
    if rotations is not None:
        k = max(1, int(choose_stride))
        with torch.no_grad():
            sub_t, sub_p, sub_v = target[..., ::k, ::k], pred.detach()[..., ::k, ::k], valid[..., ::k, ::k]
            cands = symmetric_targets(sub_t, rotations, scale)  # (S, B, 3, h, w)
            err = ((sub_p[None] - cands).abs().sum(2) * sub_v[None]).sum((2, 3))  # (S, B)
            best = err.argmin(0)
            m = normalised_rotations(rotations, scale)[best]  # (B, 3, 3)
            target = torch.einsum("bij,bjhw->bihw", m, target)
    l1 = (pred - target).abs().sum(1)
    s = log_scale.clamp(-8, 4)
    per_pixel = l1 + 0.1 * (l1.detach() * torch.exp(-s) + s)
    loss = ((per_pixel * valid).sum((1, 2)) / n).mean()
    mean_l1 = ((l1 * valid).sum() / valid.sum().clamp_min(1.0)).detach()
    return loss, mean_l1


def downsample_targets(mask: torch.Tensor, coords: torch.Tensor, stride: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Targets at the network's output stride.

    An output pixel covers ``stride x stride`` input pixels: its mask target is their mean
    (> 0.5 -> object), its coordinates the mean over the covered object pixels, and it counts
    for the coordinate loss only when at least 3/4 of them are object.

    Returns:
        ``(mask (B, h, w), coords (B, 3, h, w), valid (B, h, w))`` float32.

    Shape:
        mask (B, H, W), coords (B, 3, H, W) -> h = H / stride, w = W / stride
    """
    frac = F.avg_pool2d(mask[:, None], stride)[:, 0]
    csum = F.avg_pool2d(coords * mask[:, None], stride)
    c = csum / frac.clamp_min(1e-6)[:, None]
    return (frac > 0.5).float(), c, (frac >= 0.75).float()
