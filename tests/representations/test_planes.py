"""Tests of local RANSAC plane detection."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ConfigError, RecordError
from pgpose.representations.planes import PlaneDetectionConfig, PlaneSet, detect_planes, plane_change

SIZE = np.array([0.2, 0.15, 0.1])


def box_cloud(n: int, noise: float, seed: int = 0) -> np.ndarray:
    """Points on the 6 faces of an axis-aligned box centred at the origin."""
    rng = np.random.default_rng(seed)
    half = SIZE / 2
    faces = []
    for ax in range(3):
        for sign in (-1, 1):
            p = rng.uniform(-half, half, (n // 6, 3))
            p[:, ax] = sign * half[ax]
            faces.append(p)
    pts = np.concatenate(faces)
    return pts + rng.normal(0, noise, pts.shape)


FACES = [(ax, s) for ax in range(3) for s in (-1, 1)]


@pytest.fixture(scope="module")
def box_planes():
    pts = box_cloud(12000, 0.0005)
    return pts, detect_planes(pts)


def test_box_faces_found(box_planes):
    pts, planes = box_planes
    assert len(planes) >= 6
    big = planes.counts >= 0.5 * len(pts) / 6
    assert big.sum() == 6
    for ax, s in FACES:
        target = np.zeros(3)
        target[ax] = s
        ang = np.degrees(np.arccos(np.clip(planes.normals[big] @ target, -1, 1)))
        i = int(ang.argmin())
        assert ang[i] < 2.0  # outward normal within a few degrees
        assert abs(planes.offsets[big][i] + SIZE[ax] / 2) < 0.002
    assert (planes.labels >= 0).mean() > 0.8
    assert np.array_equal(np.bincount(planes.labels[planes.labels >= 0], minlength=len(planes)), planes.counts)


def test_deterministic_for_seed(box_planes):
    pts, planes = box_planes
    again = detect_planes(pts)
    assert np.array_equal(planes.labels, again.labels)
    assert np.allclose(planes.normals, again.normals)
    other = detect_planes(pts, cfg=PlaneDetectionConfig(seed=5))
    change = plane_change(planes, other, max_dist=0.002)
    assert change.converged(angle_deg=1.0, unmatched=0.05)
    shifted = detect_planes(pts * np.array([1.0, 1.0, 1.5]))  # the z faces move by 2.5 cm
    assert plane_change(planes, shifted, max_dist=0.002).unmatched > 0.2


def test_assign_and_json(tmp_path, box_planes):
    pts, planes = box_planes
    q = np.array([[0.1 + 0.001, 0.0, 0.0], [0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, -0.075, 0.01]])
    labels = planes.assign(q, max_dist=0.003)
    assert labels[1] == -1 and labels[2] == -1  # inside the box / beyond the +x face's extent
    assert np.allclose(np.abs(planes.normals[labels[0]]), [1, 0, 0], atol=0.03)
    assert np.allclose(np.abs(planes.normals[labels[3]]), [0, 1, 0], atol=0.03)
    nrm = np.tile([0.0, 0.0, 1.0], (4, 1))
    assert planes.assign(q, max_dist=0.003, normals=nrm, max_angle_deg=30)[0] == -1
    path = planes.save(tmp_path / "planes.json")
    back = PlaneSet.load(path)
    assert np.allclose(back.normals, planes.normals) and np.array_equal(back.labels, planes.labels)
    assert np.array_equal(back.assign(q, 0.003), labels)
    (tmp_path / "bad.json").write_text('{"format": "pgpose-planes", "version": 9, "planes": []}')
    with pytest.raises(RecordError, match="newer"):
        PlaneSet.load(tmp_path / "bad.json")


def test_large_cloud_finds_the_six_faces():
    pts = box_cloud(50000, 0.0005, seed=1)
    planes = detect_planes(pts)
    assert (planes.counts >= 5000).sum() == 6


def test_too_few_points():
    planes = detect_planes(np.zeros((10, 3)))
    assert len(planes) == 0 and np.all(planes.labels == -1)


def roof_cloud(n: int = 6000, height: float = 0.006, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A face z = 0 over 0.2 x 0.1 m under a tent-shaped outward bulge (as a visual hull leaves
    over a face no silhouette touches): zero at the edges y = +-0.05, ``height`` along y = 0."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([-0.1, -0.05], [0.1, 0.05], (n, 2))
    z = height * (1 - np.abs(xy[:, 1]) / 0.05) + rng.normal(0, 0.0003, n)
    nrm = np.stack([np.zeros(n), np.sign(xy[:, 1]) * height / 0.05, np.ones(n)], 1)
    return np.column_stack([xy, z]), nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def test_offset_quantile_lays_a_bulging_face_through_its_edges():
    pts, nrm = roof_cloud()
    loose = dict(distance_threshold=0.05, normal_threshold_deg=25.0, merge_angle_deg=15.0)
    ls = detect_planes(pts, nrm, PlaneDetectionConfig(**loose), diameter=0.2)
    low = detect_planes(pts, nrm, PlaneDetectionConfig(**loose, offset_quantile=0.05), diameter=0.2)
    assert len(ls) == len(low) == 1  # the whole roof is one plane
    np.testing.assert_allclose(low.normals, ls.normals)
    np.testing.assert_allclose(low.bounds, ls.bounds)
    # the least-squares plane sits in the middle of the bulge, the 5 % quantile near the true face z = 0
    z_ls, z_low = -ls.offsets[0] * ls.normals[0, 2], -low.offsets[0] * low.normals[0, 2]
    assert z_ls > 0.0025
    assert abs(z_low) < 0.001


def test_offset_quantile_out_of_range():
    with pytest.raises(ConfigError, match="offset_quantile"):
        detect_planes(box_cloud(600, 0.0), cfg=PlaneDetectionConfig(offset_quantile=1.5))
