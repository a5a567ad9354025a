"""Combining the outputs of several CorrNets trained for one object (an ensemble).

Two trainings of the same network from different seeds disagree on many pixels of a query crop
(on the synthetic test sequences one retraining moves an object's PnP success by up to 13 points,
frame by frame either way). Averaging their coordinates cancels much of that noise, and where
they disagree the coordinates are unreliable, which the combined confidence says.

For a symmetric object each network is trained with the min-over-symmetries loss, so each picks
its own turn about the axis: a member's coordinates are first turned onto the first member's by
the rotation about the axis that brings them closest on the pixels both call object.
"""

from __future__ import annotations

import torch

from pgpose.correspondences.learned.symmetry import symmetric_targets
from pgpose.errors import ShapeError

#: Rotations about the symmetry axis tried when aligning members (10 degree steps).
ALIGN_STEPS = 36


def align_to_first(coords: torch.Tensor, prob: torch.Tensor, rotations: torch.Tensor,
                   scale: torch.Tensor) -> torch.Tensor:
    """Turn every member's coordinates about the symmetry axis onto the first member's.

    Args:
        coords: normalised coordinates of each member.
        prob: object probabilities of each member (pixels where both exceed 0.5 decide).
        rotations: rotations about the symmetry axis to choose from (the first the identity).
        scale: (3,) per-axis normalisation of the coordinates.

    Returns:
        The aligned coordinates (member 0 unchanged; a member with no pixel in common with
        member 0 is left as it is).

    Shape:
        coords (M, 3, h, w), prob (M, h, w), rotations (S, 3, 3) -> (M, 3, h, w)
    """
    out = [coords[0]]
    for m in range(1, coords.shape[0]):
        both = ((prob[0] > 0.5) & (prob[m] > 0.5)).to(coords.dtype)
        if float(both.sum()) < 1:
            out.append(coords[m])
            continue
        cands = symmetric_targets(coords[m : m + 1], rotations, scale)[:, 0]  # (S, 3, h, w)
        err = ((cands - coords[0][None]).abs().sum(1) * both[None]).sum((1, 2))
        out.append(cands[int(err.argmin())])
    return torch.stack(out)


def combine(prob: torch.Tensor, coords: torch.Tensor, log_scale: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """One prediction from the (aligned) predictions of several members.

    The probability is the members' mean; the coordinates their mean weighted by each member's
    confidence ``exp(-s)``; the log-scale (expected L1 error of the coordinates, see
    :func:`~.losses.coord_loss`) ``log(mean exp(s) + d)`` where ``d`` is the members' mean L1
    distance to the combined coordinates, so pixels the members disagree on rank as unreliable.
    One member is returned as it is.

    Shape:
        prob (M, h, w), coords (M, 3, h, w), log_scale (M, h, w) ->
        ``(prob (h, w), coords (3, h, w), log_scale (h, w))``
    """
    if coords.dim() != 4 or coords.shape[1] != 3 or prob.shape != coords[:, 0].shape or log_scale.shape != prob.shape:
        raise ShapeError(f"ensemble.combine: expected prob (M, h, w), coords (M, 3, h, w), log_scale (M, h, w), got "
                         f"{tuple(prob.shape)}, {tuple(coords.shape)}, {tuple(log_scale.shape)}")
    if coords.shape[0] == 1:
        return prob[0], coords[0], log_scale[0]
    s = log_scale.clamp(-8, 4)
    w = torch.softmax(-s, 0)  # exp(-s_m) / sum exp(-s_k) per pixel
    c = (w[:, None] * coords).sum(0)
    spread = (coords - c[None]).abs().sum(1).mean(0)
    ls = torch.log(torch.exp(s).mean(0) + spread)
    return prob.mean(0), c, ls


def combine_outputs(outs: list[dict[str, torch.Tensor]], index: int, rotations: torch.Tensor | None,
                    scale: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """One image's prediction from the members' raw network outputs.

    Args:
        outs: each member's CorrNet output (``mask`` logits, normalised ``coords``, ``log_scale``).
        index: the image of the batch.
        rotations: rotations about the symmetry axis to align members with, or None (an
            asymmetric object).
        scale: (3,) per-axis normalisation of the coordinates.

    Returns:
        ``(prob (h, w), coords (3, h, w), log_scale (h, w))`` as :func:`combine` gives them.
    """
    prob = torch.sigmoid(torch.stack([o["mask"][index] for o in outs]))
    coords = torch.stack([o["coords"][index] for o in outs])
    if rotations is not None and len(outs) > 1:
        coords = align_to_first(coords, prob, rotations, scale)
    return combine(prob, coords, torch.stack([o["log_scale"][index] for o in outs]))
