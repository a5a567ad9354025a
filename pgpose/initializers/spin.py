"""A spin axis: the axis an object's shape is (nearly) a surface of revolution about.

A mug is a cylinder with a handle: turned about its axis, only the handle moves. The learned
correspondences on its texture-free body carry little about that turn (the baked shading does,
and the query's lighting moves it), and the refiner's silhouette term has a narrow basin around
the right turn (the handle's outline) and a plateau elsewhere, so a pose the correspondences set
60 degrees off stays there. :func:`spin_axis` finds such an axis from the record's
``points.ply``; the pose pipeline then scores turns of a refined pose about it by silhouette
(``PipelineConfig.spin_step_deg``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pgpose.geometry.so3 import so3_exp, so3_log
from pgpose.initializers.symmetry import _icp, centred_sample, hemisphere_axes


@dataclass(frozen=True)
class SpinAxis:
    """An object-frame axis of near-rotational symmetry.

    Attributes:
        direction: (3,) unit direction.
        point: (3,) a point on the axis (object frame, metres).
        chamfer: the worst mean nearest-neighbour distance, over the checked angles, of the
            points turned about the axis to the points, as a fraction of the diameter.
    """

    direction: np.ndarray
    point: np.ndarray
    chamfer: float

    def turn(self, angle_deg: float) -> np.ndarray:
        """(4, 4) object-frame transform ``S`` turning by ``angle_deg`` about the axis (a pose
        ``T`` turned is ``T @ S``)."""
        R = so3_exp(torch.from_numpy(self.direction * np.radians(angle_deg))[None]).numpy()[0]
        S = np.eye(4)
        S[:3, :3] = R
        S[:3, 3] = self.point - R @ self.point
        return S


def _turn_chamfer(tree, Q: np.ndarray, direction: np.ndarray, point: np.ndarray, angle_deg: float) -> float:
    R = so3_exp(torch.from_numpy(direction * np.radians(angle_deg))[None]).numpy()[0]
    X = (Q - point) @ R.T + point
    return float(tree.query(X)[0].mean())


def spin_axis(points: np.ndarray, diameter: float, max_chamfer: float = 0.04, axes: int = 300,
              check_deg: tuple[float, ...] = (45.0, 90.0, 135.0, 180.0), sample: int = 3000,
              icp_iterations: int = 15, seed: int = 0) -> SpinAxis | None:
    """The axis about which the object's points nearly map onto themselves at every angle.

    Candidate axes through the centroid are scored by a quarter turn; the best is polished by
    ICP (which moves it off the centroid, onto a mug's body axis rather than between body and
    handle) and accepted when turns by every angle of ``check_deg`` leave the points within
    ``max_chamfer`` of themselves (a box fails at 45 degrees, a wedge at 90).

    Args:
        points: (N, 3) object-frame points (``points.ply``).
        diameter: object diameter (metres); distances are relative to it.
        max_chamfer: largest accepted mean nearest-neighbour distance, fraction of the diameter.
        axes: candidate axes over the hemisphere.
        check_deg: turn angles that must all map the points onto themselves.
        sample: points used (a seeded subsample).
        icp_iterations: ICP steps polishing the quarter turn.
        seed: subsampling seed.

    Returns:
        The :class:`SpinAxis`, or None when the shape has none.

    Raises:
        ShapeError: ``points`` is not (N, 3) with N >= 10.
    """
    c, Q, tree = centred_sample(points, sample, seed, "spin_axis")
    cand = hemisphere_axes(axes)
    scores = [_turn_chamfer(tree, Q, a, np.zeros(3), 90.0) for a in cand]
    a0 = cand[int(np.argmin(scores))]
    R0 = so3_exp(torch.from_numpy(a0 * np.pi / 2)[None]).numpy()[0]
    R, t = _icp(tree, Q, R0, icp_iterations)
    w = so3_log(torch.from_numpy(R)[None]).numpy()[0]
    if np.linalg.norm(w) < 1e-6:
        return None
    direction = w / np.linalg.norm(w)
    point = np.linalg.lstsq(np.eye(3) - R, t, rcond=None)[0]  # (I - R) p = t, min-norm (free along the axis)
    point = point - direction * float(point @ direction)
    worst = max(_turn_chamfer(tree, Q, direction, point, ang) for ang in check_deg) / diameter
    if worst > max_chamfer:
        return None
    return SpinAxis(direction, point + c, worst)


__all__ = ["SpinAxis", "spin_axis"]
