from __future__ import annotations

import numpy as np
import pytest

from pgpose import registry
from pgpose.errors import ShapeError
from pgpose.eval import metrics


def rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float) * 0.05


def test_add_cube_known_rotation() -> None:
    # 90 degrees about z moves each corner (±a, ±a, z) by a*sqrt(2)*sqrt(2) = 2a... computed by hand:
    # corner (a, b) -> (-b, a); distance |(a+b, b-a)| = sqrt(2 (a^2+b^2)) = sqrt(2*2*0.05^2) = 0.1
    e = metrics.add(rot_z(90), np.zeros(3), np.eye(3), np.zeros(3), CUBE)
    assert e == pytest.approx(0.1)
    # ADD-S of the cube under a 90-degree symmetry rotation is 0
    assert metrics.adi(rot_z(90), np.zeros(3), np.eye(3), np.zeros(3), CUBE) == pytest.approx(0.0)


def test_translation_only() -> None:
    t = np.array([0.03, 0.0, 0.04])
    assert metrics.add(np.eye(3), t, np.eye(3), np.zeros(3), CUBE) == pytest.approx(0.05)
    assert metrics.te(t, np.zeros(3)) == pytest.approx(0.05)


def test_cylinder_about_axis() -> None:
    ang = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    z = np.linspace(-0.1, 0.1, 11)
    pts = np.array([[0.04 * np.cos(a), 0.04 * np.sin(a), h] for a in ang for h in z])
    R = rot_z(37)
    assert metrics.adi(R, np.zeros(3), np.eye(3), np.zeros(3), pts) < 1e-3
    assert metrics.add(R, np.zeros(3), np.eye(3), np.zeros(3), pts) > 0.02


def test_rotation_error_and_cm_degree() -> None:
    assert metrics.re(rot_z(30), np.eye(3)) == pytest.approx(30.0)
    assert metrics.re(np.eye(3), np.eye(3)) == pytest.approx(0.0, abs=1e-6)
    assert metrics.cm_degree_correct(rot_z(2), [0.02, 0, 0], np.eye(3), [0, 0, 0], 3, 3)
    assert not metrics.cm_degree_correct(rot_z(4), [0.02, 0, 0], np.eye(3), [0, 0, 0], 3, 3)
    assert not metrics.cm_degree_correct(rot_z(2), [0.04, 0, 0], np.eye(3), [0, 0, 0], 3, 3)


def test_proj2d() -> None:
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    t = np.array([0, 0, 1.0])
    # shifting by 1 cm in x at 1 m is 5 px for every point
    e = metrics.proj(np.eye(3), t + [0.01, 0, 0], np.eye(3), t, K, CUBE)
    assert e == pytest.approx(5.0, rel=0.05)


def test_pose_errors_bundle() -> None:
    T = np.eye(4)
    T[:3, 3] = [0, 0, 0.5]
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    out = metrics.pose_errors(T, T, CUBE, K, diameter=0.17, symmetric=False)
    assert out["adds_0.1d"] and out["1cm1deg"] and out["proj2d_5px"] and out["adds"] == 0.0


def test_shapes_checked() -> None:
    with pytest.raises(ShapeError, match=r"\(N, 3\)"):
        metrics.add(np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros((4, 2)))


def test_registered() -> None:
    assert {"add", "adi", "proj", "re", "te"} <= set(registry.list("metric"))
    assert registry.get("metric", "adi").obj is metrics.adi
