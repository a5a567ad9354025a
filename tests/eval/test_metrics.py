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


def rot_x(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[1.0, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _cylinder(n_ang: int = 90) -> np.ndarray:
    ang = np.linspace(0, 2 * np.pi, n_ang, endpoint=False)
    z = np.linspace(-0.08, 0.08, 9)
    side = [[0.03 * np.cos(a), 0.03 * np.sin(a), h] for a in ang for h in z]
    caps = [[r * np.cos(a), r * np.sin(a), h] for a in ang for r in (0.01, 0.02) for h in (-0.08, 0.08)]
    return np.array(side + caps)


def test_symmetric_equivalent_turns_the_truth_about_the_axis() -> None:
    pts = _cylinder()
    R_gt, t_gt = rot_x(30), np.array([0.0, 0.0, 0.6])
    R_est = R_gt @ rot_z(100)  # the same cylinder, turned about its own axis
    R, t, found = metrics.symmetric_equivalent(R_est, t_gt, R_gt, t_gt, pts)
    assert found and metrics.re(R_est, R) < 1.0 and metrics.te(t, t_gt) < 1e-3
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    T_est, T_gt = np.eye(4), np.eye(4)
    T_est[:3, :3], T_est[:3, 3], T_gt[:3, :3], T_gt[:3, 3] = R_est, t_gt + [0.005, 0, 0], R_gt, t_gt
    sym = metrics.pose_errors(T_est, T_gt, pts, K, diameter=0.17, symmetric=True)
    plain = metrics.pose_errors(T_est, T_gt, pts, K, diameter=0.17, symmetric=False)
    assert sym["re_deg"] < 1.0 and sym["1cm1deg"] and sym["proj2d_px"] < 5.0  # 5 mm at 0.6 m: ~4 px
    assert plain["re_deg"] == pytest.approx(100.0, abs=1e-6) and not plain["1cm1deg"]


def test_symmetric_equivalent_keeps_a_tilt_of_the_axis() -> None:
    pts = _cylinder()
    R_gt, t = np.eye(3), np.array([0.0, 0.0, 0.6])
    R_est = rot_x(10) @ rot_z(60)  # turned about the axis (free) and the axis tilted by 10 degrees (an error)
    R, _, found = metrics.symmetric_equivalent(R_est, t, R_gt, t, pts)
    assert found and metrics.re(R_est, R) == pytest.approx(10.0, abs=1.0)


def test_symmetric_equivalent_of_a_shape_without_symmetry_is_the_truth() -> None:
    pts = np.random.default_rng(0).normal(size=(400, 3)) * [0.05, 0.03, 0.02]
    R_gt, t = rot_x(20), np.array([0.0, 0.0, 0.5])
    R, t_eq, _ = metrics.symmetric_equivalent(R_gt @ rot_z(90), t, R_gt, t, pts)
    assert metrics.re(R, R_gt) < 1e-3 and metrics.te(t_eq, t) < 1e-6


def test_score_row_scores_a_journal_row_again() -> None:
    from pgpose.eval.runner import score_row

    pts = _cylinder()
    T_gt, T_est = np.eye(4), np.eye(4)
    T_gt[:3, 3] = T_est[:3, 3] = [0.0, 0.0, 0.6]
    T_est[:3, :3] = rot_z(45)
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    row = {"T_gt": T_gt.tolist(), "K": K.tolist(), "diameter": 0.17, "symmetric": True, "T_init": None,
           "T_est": T_est.tolist(), "refined": {"re_deg": 45.0, "5cm5deg": False},  # as an older metric scored it
           "refiner": {"hypotheses": [{"T_cam_obj": T_gt.tolist()}]}}
    out = score_row(row, pts)
    assert out is row and row["init"] is None and row["init_best"] is None
    assert row["refined"]["re_deg"] < 1.0 and row["refined"]["5cm5deg"] and row["refined"]["adds_0.1d"]
    assert row["refined_best"]["adds"] == 0.0 and row["refined_best"]["hypothesis"] == 1
    assert score_row({"T_est": None}, pts) == {"T_est": None}  # a row older than the fields is left as it was
