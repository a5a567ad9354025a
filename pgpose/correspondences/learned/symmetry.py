"""Rotational symmetry of an object and the min-over-symmetries coordinate loss.

Rule for the symmetry axis (records only say *whether* an object is symmetric): the axis is the
object box's principal axis whose two other extents are equal (within ``tolerance``), through
the box centre. Ties (a cube-like box) and boxes with no such axis resolve to ``z``, which is the
revolution axis of every symmetric family of the synthetic generator
(:mod:`pgpose.data.synth.shapes` revolves profiles about +z and centres shapes on their box).
A continuous symmetry is handled with a discrete set of rotations about the axis.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from pgpose.errors import ShapeError


def box_frame(box3d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and extent of an axis-aligned object box.

    Args:
        box3d: (8, 3) box corners in the object frame.

    Returns:
        ``(centre (3,), extent (3,))``: the box centre and its side lengths (at least 1e-6).
    """
    box = np.asarray(box3d, dtype=np.float64)
    if box.shape != (8, 3):
        raise ShapeError(f"box_frame: expected box corners of shape (8, 3), got {box.shape}")
    lo, hi = box.min(0), box.max(0)
    return (lo + hi) / 2, np.maximum(hi - lo, 1e-6)


def symmetry_axis(box3d: np.ndarray, tolerance: float = 0.05) -> int:
    """Index (0=x, 1=y, 2=z) of the rotational symmetry axis of a symmetric object's box.

    Args:
        box3d: (8, 3) box corners.
        tolerance: relative difference under which two extents count as equal.

    Returns:
        The axis whose two perpendicular extents are the most equal; ``2`` (z) when it ties or
        when no axis has equal perpendicular extents.
    """
    _, ext = box_frame(box3d)
    diffs = []
    for k in range(3):
        a, b = (ext[i] for i in range(3) if i != k)
        diffs.append(abs(a - b) / max(a, b))
    best = int(np.argmin(diffs))
    if diffs[best] > tolerance or diffs[2] <= diffs[best] + 1e-9:
        return 2
    return best


def axis_rotations(axis: int, steps: int) -> torch.Tensor:
    """Rotations by ``2 pi k / steps`` about a coordinate axis, k = 0..steps-1.

    Returns:
        (steps, 3, 3) float32 rotation matrices (the first is the identity).
    """
    if steps < 1:
        raise ShapeError(f"axis_rotations: steps must be >= 1, got {steps}")
    i, j = [a for a in range(3) if a != axis]
    out = torch.zeros(steps, 3, 3)
    for k in range(steps):
        c, s = math.cos(2 * math.pi * k / steps), math.sin(2 * math.pi * k / steps)
        out[k, axis, axis] = 1.0
        out[k, i, i], out[k, i, j], out[k, j, i], out[k, j, j] = c, -s, s, c
    return out


def normalised_rotations(rotations: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """Rotations about the axis as they act on normalised coordinates: ``diag(1/s) R diag(s)``.

    Shape:
        rotations (S, 3, 3), scale (3,) -> (S, 3, 3)
    """
    return rotations * scale.view(1, 1, 3) / scale.view(1, 3, 1)


def symmetric_targets(target: torch.Tensor, rotations: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """Every symmetric equivalent of normalised coordinate maps.

    Coordinates are normalised as ``(X - centre) / scale`` (per axis), so a rotation about the
    axis through the centre acts as ``scale^-1 R scale`` on them.

    Args:
        target: normalised coordinates.
        rotations: rotations about the symmetry axis.
        scale: (3,) per-axis normalisation scale.

    Returns:
        The rotated targets.

    Shape:
        target (B, 3, H, W), rotations (S, 3, 3) -> (S, B, 3, H, W)
    """
    if target.dim() != 4 or target.shape[1] != 3:
        raise ShapeError(f"symmetric_targets: expected (B, 3, H, W) coordinates, got {tuple(target.shape)}")
    return torch.einsum("sij,bjhw->sbihw", normalised_rotations(rotations, scale), target)
