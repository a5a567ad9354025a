"""Spin axes: the axis a shape is nearly a surface of revolution about (a mug's body)."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ShapeError
from pgpose.initializers.spin import SpinAxis, spin_axis


def _cylinder(radius: float, height: float, n: int, rng: np.random.Generator, centre=(0.0, 0.0)) -> np.ndarray:
    a = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(-height / 2, height / 2, n)
    return np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), z], 1)


def _mug(rng: np.random.Generator) -> np.ndarray:
    """A cylinder of radius 4 cm with a handle (a half ring of 600 points) on its -x side."""
    body = _cylinder(0.04, 0.1, 5000, rng)
    t = rng.uniform(-np.pi / 2, np.pi / 2, 600)
    handle = np.stack([-0.04 - 0.025 * np.cos(t), rng.normal(0, 0.002, 600), 0.03 * np.sin(t)], 1)
    return np.concatenate([body, handle])


def test_a_mug_has_its_body_axis(rng) -> None:
    pts = _mug(rng) + np.array([0.01, -0.02, 0.005])
    diameter = 0.15
    axis = spin_axis(pts, diameter)
    assert axis is not None
    assert abs(abs(axis.direction[2]) - 1.0) < 1e-3
    # on the body's axis (x = 0.01, y = -0.02), not through the centroid, which the handle pulls aside
    assert np.allclose(axis.point[:2], [0.01, -0.02], atol=0.002)
    assert 0.0 < axis.chamfer < 0.04


def test_a_perfect_cylinder_turns_onto_itself_and_a_box_does_not(rng) -> None:
    cyl = _cylinder(0.04, 0.1, 5000, rng)
    axis = spin_axis(cyl, 0.13)
    assert axis is not None and axis.chamfer < 0.015  # the pipeline leaves such symmetries alone
    p = rng.uniform(-1, 1, (5000, 3))
    face = rng.integers(0, 3, 5000)
    p[np.arange(5000), face] = np.sign(rng.uniform(-1, 1, 5000))
    box = p * np.array([0.03, 0.05, 0.08])
    assert spin_axis(box, 0.2) is None


def test_turns_keep_the_axis_fixed_and_compose() -> None:
    axis = SpinAxis(np.array([0.0, 0.0, 1.0]), np.array([0.01, 0.02, 0.0]), 0.02)
    S = axis.turn(90.0)
    on_axis = np.array([0.01, 0.02, 0.3, 1.0])
    assert np.allclose(S @ on_axis, on_axis)
    assert np.allclose(S[:3, :3] @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-12)
    assert np.allclose(axis.turn(30.0) @ axis.turn(60.0), S)
    assert np.allclose(axis.turn(360.0), np.eye(4), atol=1e-12)


def test_shape_check() -> None:
    with pytest.raises(ShapeError, match="spin_axis"):
        spin_axis(np.zeros((5, 3)), 1.0)


def test_far_maxima_are_circular_local_maxima_away_from_the_pose() -> None:
    from pgpose.initializers.spin import far_maxima

    angles = np.arange(15.0, 360.0, 15.0)  # 23 turns
    ious = np.linspace(0.5, 0.6, len(angles))  # rising: a maximum at 345 degrees, 15 from the pose
    ious[1] = 0.95   # 30 degrees: a peak, far enough
    ious[0] = 0.9    # 15 degrees: near the pose (and below its neighbour)
    ious[10] = 0.9   # 165 degrees: a peak
    assert list(far_maxima(angles, ious, 30.0)) == [1, 10]


def test_turn_spread_is_the_widest_turn_that_fits_as_well() -> None:
    from pgpose.initializers.spin import turn_spread

    angles = np.arange(0.0, 360.0, 15.0)  # the pose itself at 0
    peak = np.where(angles == 0.0, 0.98, 0.90)  # a handle in view: one narrow peak
    assert turn_spread(angles, peak, 0.98) == 0.0
    plateau = peak.copy()
    plateau[(angles <= 45.0) | (angles >= 300.0)] = 0.978  # a hidden handle: -60 .. +45 fit alike
    assert turn_spread(angles, plateau, 0.98) == 60.0
    assert turn_spread(angles, plateau, 0.98, tolerance=0.001) == 0.0
    # measured from a kept turn at 30 degrees: the far end of the plateau is 90 degrees away
    assert turn_spread(angles, plateau, 0.978, at_deg=30.0) == 90.0
    # a half turn fitting as well (a handle turned in front of the body) is the widest possible
    plateau[angles == 180.0] = 0.979
    assert turn_spread(angles, plateau, 0.98) == 180.0
    assert turn_spread(angles, np.zeros_like(angles), 0.98) == 0.0
