"""Near-symmetries found by registering a point cloud onto itself."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ShapeError
from pgpose.initializers.symmetry import hemisphere_axes, near_symmetries


def _box_surface(half: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    p = rng.uniform(-1, 1, (n, 3))
    face = rng.integers(0, 3, n)
    p[np.arange(n), face] = np.sign(rng.uniform(-1, 1, n))
    return p * half


def _angle(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def test_a_box_has_its_three_half_turns(rng) -> None:
    half = np.array([0.03, 0.05, 0.08])
    pts = _box_surface(half, 6000, rng) + np.array([0.1, -0.2, 0.05])
    diameter = float(2 * np.linalg.norm(half))
    syms = near_symmetries(pts, diameter, max_chamfer=0.03)
    assert len(syms) == 3
    axes = []
    for S in syms:
        assert _angle(S[:3, :3]) > 175
        w, v = np.linalg.eigh(S[:3, :3] + S[:3, :3].T)
        axes.append(int(np.argmax(np.abs(v[:, -1]))))
        # the transform maps the cloud onto itself
        moved = pts @ S[:3, :3].T + S[:3, 3]
        assert np.abs(np.sort(moved, 0) - np.sort(pts, 0)).mean() < 0.01 * diameter
    assert sorted(axes) == [0, 1, 2]


def test_quarter_turns_are_found_both_ways(rng) -> None:
    """A square prism, tall along z, turned by +90 and by -90 degrees about z: both are found
    (axes only span a hemisphere, so the -90 turn needs the negated axes)."""
    half = np.array([0.04, 0.04, 0.1])
    pts = _box_surface(half, 6000, rng)
    syms = near_symmetries(pts, float(2 * np.linalg.norm(half)), max_chamfer=0.03, max_count=6)
    quarter = [S[:3, :3] for S in syms if abs(_angle(S[:3, :3]) - 90) < 5]
    signs = sorted(int(np.sign(R[1, 0])) for R in quarter)  # sin of the turn about z
    assert signs == [-1, 1] and all(abs(R[2, 2]) > 0.99 for R in quarter)


def test_an_asymmetric_cloud_has_none(rng) -> None:
    half = np.array([0.03, 0.05, 0.08])
    pts = _box_surface(half, 3000, rng)
    bump = rng.normal(0, 0.01, (1500, 3)) + np.array([0.03, 0.04, 0.07])  # a lump on one corner
    assert near_symmetries(np.concatenate([pts, bump]), float(2 * np.linalg.norm(half)), max_chamfer=0.01) == []


def test_axes_and_shape_checks() -> None:
    a = hemisphere_axes(50)
    assert a.shape == (50, 3) and np.allclose(np.linalg.norm(a, axis=1), 1) and (a[:, 2] >= 0).all()
    with pytest.raises(ShapeError, match="N >= 10"):
        near_symmetries(np.zeros((5, 3)), 1.0)
