"""Near-symmetries of an object's shape, found by registering its point cloud onto itself.

A low-texture object that looks alike under a rotation (a carton turned 180 degrees about its
long axis, a wedge about an axis near its length) gives learned correspondences that are
confidently wrong by that rotation. :func:`near_symmetries` finds such rotations from the
record's ``points.ply``: rotations by 180 degrees (and by +-90) through the centroid about axes
spread over the hemisphere are scored by the mean nearest-neighbour distance of the rotated
cloud to itself; the best ones under ``max_chamfer`` are polished by ICP and returned as object-frame
transforms ``S`` (a pose ``T`` then has the flipped hypothesis ``T @ S``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from pgpose.errors import ShapeError
from pgpose.eval.metrics import re
from pgpose.geometry.rigid import rigid_fit
from pgpose.geometry.so3 import so3_exp


def hemisphere_axes(n: int) -> np.ndarray:
    """(n, 3) unit axes spread evenly over the upper hemisphere (a Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    polar = np.arccos(1.0 - i / n)
    azimuth = np.pi * (1.0 + 5.0**0.5) * i
    return np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], 1)


def shape_points(record: Any) -> np.ndarray:
    """(N, 3) object-frame points of a record's shape: ``points.ply``, else the Gaussians' centres."""
    cloud = getattr(record, "points", None)
    return cloud.points if cloud is not None else record.gaussians.means.detach().double().numpy()


def centred_sample(points: np.ndarray, sample: int, seed: int, where: str):
    """A seeded subsample of at most ``sample`` points, centred: ``(centroid (3,), points - centroid
    (M, 3), their KD-tree)``.

    Raises:
        ShapeError: ``points`` is not (N, 3) with N >= 10 (``where`` names the caller).
    """
    from scipy.spatial import cKDTree

    P = np.asarray(points, np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 10:
        raise ShapeError(f"{where}: expected (N, 3) points with N >= 10, got {P.shape}")
    if len(P) > sample:
        P = P[np.random.default_rng(seed).choice(len(P), sample, replace=False)]
    c = P.mean(0)
    return c, P - c, cKDTree(P - c)


def _icp(tree, Q: np.ndarray, R: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Rigid ICP of ``Q @ R.T`` onto ``Q`` (point to point); returns ``(R, t)``."""
    t = np.zeros(3)
    for _ in range(iterations):
        X = Q @ R.T + t
        dR, dt = rigid_fit(X, Q[tree.query(X)[1]])
        R, t = dR @ R, dR @ t + dt
    return R, t


def near_symmetries(points: np.ndarray, diameter: float, max_chamfer: float = 0.05, max_count: int = 3,
                    axes: int = 300, angles_deg: tuple[float, ...] = (180.0, 90.0), sample: int = 3000,
                    icp_iterations: int = 15, seed: int = 0) -> list[np.ndarray]:
    """Rotations that map the object's point cloud (nearly) onto itself.

    Args:
        points: (N, 3) object-frame points (``points.ply``).
        diameter: object diameter (metres); distances are scored relative to it.
        max_chamfer: keep rotations whose mean nearest-neighbour distance, before ICP, is below
            this fraction of the diameter.
        max_count: at most this many rotations, best first.
        axes: candidate axes over the hemisphere.
        angles_deg: candidate rotation angles about each axis.
        sample: points used (a seeded subsample).
        icp_iterations: ICP steps polishing each kept rotation.
        seed: subsampling seed.

    Returns:
        (4, 4) object-frame transforms ``S`` (rotation about the centroid plus the ICP offset),
        no two within 20 degrees of each other, none within 30 degrees of the identity.

    Raises:
        ShapeError: ``points`` is not (N, 3) with N >= 10.
    """
    c, Q, tree = centred_sample(points, sample, seed, "near_symmetries")
    half = hemisphere_axes(axes)  # a half turn about -a is the half turn about a; other angles need both
    rotvecs = np.concatenate([h * np.radians(ang) for ang in angles_deg
                              for h in ((half,) if abs(abs(ang) - 180.0) < 1e-9 else (half, -half))])
    rotations = so3_exp(torch.from_numpy(rotvecs)).numpy()
    scored = [(float(tree.query(Q @ R.T)[0].mean()) / diameter, R) for R in rotations]
    scored.sort(key=lambda x: x[0])
    out: list[np.ndarray] = []
    for score, R in scored:
        if score > max_chamfer or len(out) >= max_count:
            break
        Rr, t = _icp(tree, Q, R, icp_iterations)
        if re(Rr, np.eye(3)) < 30.0 or any(re(Rr, S[:3, :3]) < 20.0 for S in out):
            continue
        S = np.eye(4)
        S[:3, :3] = Rr
        S[:3, 3] = c + t - Rr @ c
        out.append(S)
    return out
