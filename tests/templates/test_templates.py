"""Template viewpoints, rendering, lifting and storage."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from pgpose.errors import ConfigError, RecordError
from pgpose.pose.toy import HALF_EXTENTS, write_toy_record
from pgpose.templates import (
    TEMPLATES_FILE,
    TemplatesConfig,
    TemplateSet,
    fibonacci_sphere,
    hemisphere_directions,
    load_templates,
    look_at,
    templates_stage,
)


def test_fibonacci_sphere_is_even() -> None:
    d = fibonacci_sphere(100)
    assert d.shape == (100, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    assert np.linalg.norm(d.mean(0)) < 0.02  # balanced
    cos = d @ d.T - 2 * np.eye(100)
    nearest = np.degrees(np.arccos(np.clip(cos.max(1), -1, 1)))
    assert nearest.min() > 12.0 and nearest.max() < 25.0  # no clumps, no holes (~20 deg spacing)
    assert (d[:, 2] > 0).sum() == 50  # both hemispheres


def test_hemisphere_keeps_one_half() -> None:
    up = np.array([0.0, 1.0, 1.0])
    d = hemisphere_directions(40, "upper", up)
    assert d.shape == (40, 3) and np.all(d @ up > 0)
    assert np.all(hemisphere_directions(40, "lower", up) @ up < 0)
    with pytest.raises(ConfigError, match="hemisphere"):
        hemisphere_directions(10, "left", up)


@pytest.mark.parametrize("eye", [[0.3, 0.1, 0.2], [0.0, 0.0, 0.5], [0.0, 0.0, -0.5]])
def test_look_at_points_the_camera_at_the_target(eye) -> None:
    target = np.array([0.01, -0.02, 0.0])
    T = look_at(np.array(eye), target, np.array([0.0, 0.0, 1.0]))
    R, t = T[:3, :3], T[:3, 3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(-R.T @ t, eye, atol=1e-12)  # camera centre
    p = R @ target + t
    np.testing.assert_allclose(p[:2], 0.0, atol=1e-12)
    assert p[2] > 0


def test_templates_cover_the_sphere(toy_record) -> None:
    tpl = load_templates(toy_record)
    assert len(tpl) == 24 and tpl.size == 64
    assert tpl.rgb.dtype == np.uint8 and tpl.depth.dtype == np.float32
    dirs = tpl.view_dirs()
    np.testing.assert_allclose(dirs, fibonacci_sphere(24), atol=1e-6)
    frac = tpl.mask.mean(axis=(1, 2))
    assert np.all(frac > 0.05) and np.all(frac < 0.8)  # object visible and inside every view
    # the centre projects to the principal point (look-at)
    c = np.einsum("tij,j->ti", tpl.T_cam_obj[:, :3, :3], tpl.center) + tpl.T_cam_obj[:, :3, 3]
    uv = np.einsum("tij,tj->ti", tpl.K, c)
    np.testing.assert_allclose(uv[:, :2] / uv[:, 2:], 32.0, atol=1e-9)


def test_lifted_keypoints_reproject_and_lie_on_the_surface(toy_record, rng) -> None:
    tpl = load_templates(toy_record)
    half = np.array(HALF_EXTENTS)
    for i in (0, 7, 15):
        rows, cols = np.nonzero(tpl.alpha[i] > 0.95)
        pick = rng.choice(len(rows), 50, replace=False)
        xy = np.stack((cols[pick] + rng.random(50), rows[pick] + rng.random(50)), axis=1)
        p, ok = tpl.lift(i, xy)
        assert ok.all()
        T, K = tpl.T_cam_obj[i], tpl.K[i]
        pc = p @ T[:3, :3].T + T[:3, 3]
        uv = pc @ K.T
        np.testing.assert_allclose(uv[:, :2] / uv[:, 2:], xy, atol=1e-6)  # reprojects to its pixel
        # on the box surface: within the box and on (or very near) one face
        slack = np.abs(p) - half
        assert np.median(slack.max(axis=1)) < 5e-4 and np.all(slack < 5e-3)
    _, ok = tpl.lift(0, np.array([[0.2, 0.2], [-5.0, 3.0]]))
    assert not ok.any()  # background corner and outside the image


def test_round_trip_and_malformed(toy_record) -> None:
    tpl = load_templates(toy_record)
    back = TemplateSet.from_arrays(tpl.to_arrays())
    np.testing.assert_array_equal(back.rgb, tpl.rgb)
    np.testing.assert_allclose(back.alpha, tpl.alpha, atol=1e-3)
    arr = tpl.to_arrays()
    del arr["depth"]
    with pytest.raises(RecordError, match="depth"):
        TemplateSet.from_arrays(arr)


def test_templates_are_rendered_on_demand_and_cached(tmp_path) -> None:
    rec = write_toy_record(tmp_path / "r", per_metre=150.0)
    assert TEMPLATES_FILE not in rec.extra_names()
    cfg = TemplatesConfig(count=4, size=32)
    tpl = load_templates(rec, cfg)
    assert len(tpl) == 4 and list((rec.path / "cache").glob("templates-*.npz"))
    np.testing.assert_array_equal(load_templates(rec, cfg).rgb, tpl.rgb)


def test_build_stage_uses_reference_distance(tmp_path) -> None:
    from pgpose.pose.toy import box_corners, toy_box_gaussians

    views = [SimpleNamespace(T_cam_obj=torch.from_numpy(look_at(np.array(e), np.zeros(3), np.array([0.0, 0, 1]))))
             for e in ([0.4, 0, 0.1], [0, 0.4, 0.1], [0, -0.4, 0.1])]
    ctx = SimpleNamespace(obj=SimpleNamespace(box3d=box_corners()), views=views, gaussians=toy_box_gaussians(per_metre=100.0),
                          diameter=0.1, progress=None)
    out = templates_stage(ctx, TemplatesConfig(count=3, size=16))
    tpl = TemplateSet.from_arrays(out[TEMPLATES_FILE])
    assert tpl.distance == pytest.approx(np.linalg.norm([0.4, 0, 0.1]))
