"""box-grabcut on a synthetic multi-view scene; voxel carving."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from synthetic_views import iou

from pgpose import registry
from pgpose.errors import DataError, ShapeError
from pgpose.segmenters.carving import carve_visual_hull, hull_silhouette, voxel_grid
from pgpose.segmenters.projection import project_points


def test_grabcut_per_view(scene):
    seg = registry.build("segmenter", "box-grabcut")
    for f, img, true in zip(scene.frames, scene.images, scene.masks, strict=True):
        assert iou(seg.segment(f, img, box3d=scene.box3d), true) > 0.8


def test_segment_reads_image_and_uses_reproj_box(scene):
    seg = registry.build("segmenter", "box-grabcut")
    f = scene.frames[1]
    from_box = seg.segment(f, box3d=scene.box3d)  # image read from disk
    uv, _ = project_points(scene.box3d, f.K, f.T_cam_obj)
    from_reproj = seg.segment(dataclasses.replace(f, T_cam_obj=None, reproj_box=uv), scene.images[1])
    np.testing.assert_array_equal(from_box, from_reproj)


def test_sequence_carving_keeps_clean_views(scene):
    plain = registry.build("segmenter", "box-grabcut", carve=False).segment_sequence(
        scene.frames, scene.box3d, scene.images
    )
    carved = registry.build("segmenter", "box-grabcut").segment_sequence(
        scene.frames, scene.box3d, scene.images
    )
    for p, c, t in zip(plain, carved, scene.masks, strict=True):
        assert iou(c, t) > 0.8 and iou(c, t) >= iou(p, t) - 0.01
    assert (
        np.mean([iou(c, t) for c, t in zip(carved, scene.masks, strict=True)])
        >= np.mean([iou(p, t) for p, t in zip(plain, scene.masks, strict=True)]) - 0.002
    )


def test_carving_repairs_a_view_with_a_hole(scene):
    """A background-coloured patch on the object fools GrabCut in one view; the other views fix it."""
    images = [im.copy() for im in scene.images]
    rows, cols = np.nonzero(scene.masks[2])
    cy, cx = int(rows.mean()), int(cols.mean())
    images[2][cy - 7 : cy + 7, cx - 12 : cx + 12] = images[2][5:19, 5:29]
    cfg = {"vote_fraction": 0.85}  # 7 of 8 views suffice to keep a voxel
    plain = registry.build("segmenter", "box-grabcut", cfg, carve=False).segment_sequence(
        scene.frames, scene.box3d, images
    )
    carved = registry.build("segmenter", "box-grabcut", cfg).segment_sequence(
        scene.frames, scene.box3d, images
    )
    assert iou(carved[2], scene.masks[2]) > iou(plain[2], scene.masks[2]) + 0.1
    assert all(iou(c, t) > 0.9 for c, t in zip(carved, scene.masks, strict=True))
    again = registry.build("segmenter", "box-grabcut", cfg).segment_sequence(
        scene.frames, scene.box3d, images
    )
    for a, b in zip(carved, again, strict=True):
        np.testing.assert_array_equal(a, b)


def test_carve_true_masks_recovers_box(scene):
    Ks = [f.K for f in scene.frames]
    poses = [f.T_cam_obj for f in scene.frames]
    hull = carve_visual_hull(scene.masks, Ks, poses, scene.box3d, resolution=32, vote_fraction=1.0)
    true_volume = np.prod(2 * np.abs(scene.box3d).max(axis=0) / 1.25)
    volume = hull.occupancy.sum() * hull.voxel_size**3
    assert true_volume * 0.9 < volume < true_volume * 1.6  # a visual hull is a superset
    for K, T, m in zip(Ks, poses, scene.masks, strict=True):
        sil, r = hull_silhouette(hull, K, T, m.shape)
        assert r >= 1 and iou(sil, m) > 0.8 and (m & ~sil).sum() < 0.02 * m.sum()


def test_voxel_grid_is_cubic_and_centred():
    box = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.05, 0.05) for z in (0.0, 0.02)])
    origin, size, dims = voxel_grid(box, 20)
    assert dims == (20, 10, 2) and size == pytest.approx(0.01)
    np.testing.assert_allclose(origin + (np.array(dims) - 1) * size / 2, [0, 0, 0.01])


def test_errors(scene):
    seg = registry.build("segmenter", "box-grabcut")
    f = scene.frames[0]
    with pytest.raises(DataError, match="frame 0 has no pose"):
        seg.segment_sequence([dataclasses.replace(f, T_cam_obj=None)], scene.box3d, scene.images[:1])
    with pytest.raises(DataError, match="reproj_box"):
        seg.segment(f, scene.images[0])
    behind = f.T_cam_obj.copy()
    behind[2, 3] = -behind[2, 3]
    with pytest.raises(DataError, match="behind the camera"):
        seg.segment(dataclasses.replace(f, T_cam_obj=behind), scene.images[0], box3d=scene.box3d)
    with pytest.raises(ShapeError, match="box3d"):
        seg.segment_sequence(scene.frames[:1], scene.box3d[:4], scene.images[:1])
    with pytest.raises(ShapeError, match="2 images for 1 frames"):
        seg.segment_sequence(scene.frames[:1], scene.box3d, scene.images[:2])
