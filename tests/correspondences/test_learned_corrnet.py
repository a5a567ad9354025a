"""Tests of the learned correspondence network: data synthesis, network, losses, training,
the ``learned`` correspondence source and the learned segmenter."""

from __future__ import annotations

import dataclasses
import math
from itertools import product

import cv2
import numpy as np
import pytest
import torch

from pgpose.correspondences.learned import (
    CorrNet,
    CorrNetConfig,
    CorrNetModel,
    LearnedCorrespondences,
    LearnedSegmenter,
    LearnedSegmenterConfig,
    train_corrnet,
)
from pgpose.correspondences.learned.augment import (
    background_pool,
    dead_leaves,
    make_batch,
    object_palette,
    relight,
)
from pgpose.correspondences.learned.bank import (
    concat_banks,
    reference_bank,
    reference_crop_views,
    render_bank,
    sample_views,
)
from pgpose.correspondences.learned.losses import coord_loss, downsample_targets
from pgpose.correspondences.learned.symmetry import axis_rotations, symmetric_targets, symmetry_axis
from pgpose.errors import ConfigError, RecordError, ShapeError
from pgpose.record import RecordMeta, write_record
from pgpose.representations.gaussians import GaussianModel, rgb_to_sh0
from pgpose.segmenters.grabcut import grabcut_refine

HALF = np.array([0.05, 0.035, 0.025])
BOX = np.array([[(-HALF, HALF)[i][0], (-HALF, HALF)[j][1], (-HALF, HALF)[k][2]] for i, j, k in product((0, 1), repeat=3)])


def box_gaussians(n_side: int = 24) -> GaussianModel:
    """Flat Gaussians tiling the six faces of ``BOX``, one colour per face with a gradient."""
    colours = np.array([[.9, .2, .2], [.2, .8, .3], [.2, .3, .9], [.9, .8, .2], [.8, .3, .8], [.3, .8, .8]])
    means, scales, cols = [], [], []
    face = 0
    for ax in range(3):
        for sign in (-1, 1):
            a, b = [i for i in range(3) if i != ax]
            u, v = (x.ravel() for x in np.meshgrid(np.linspace(-1, 1, n_side), np.linspace(-1, 1, n_side)))
            p = np.zeros((u.size, 3))
            p[:, a], p[:, b], p[:, ax] = u * HALF[a] * 0.97, v * HALF[b] * 0.97, sign * HALF[ax]
            s = np.full((u.size, 3), 1e-4)
            s[:, a], s[:, b] = 2.4 * HALF[a] / n_side, 2.4 * HALF[b] / n_side
            means.append(p)
            scales.append(s)
            cols.append(np.clip(colours[face] * (0.7 + 0.3 * u[:, None]), 0, 1))
            face += 1
    n = sum(len(m) for m in means)
    sh = torch.zeros(n, 1, 3)
    sh[:, 0] = rgb_to_sh0(torch.tensor(np.concatenate(cols), dtype=torch.float32))
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1
    return GaussianModel(torch.tensor(np.concatenate(means), dtype=torch.float32), quats,
                         torch.tensor(np.log(np.concatenate(scales)), dtype=torch.float32), torch.full((n,), 4.0), sh)


def ref_poses(n: int = 24) -> np.ndarray:
    """Cameras on a spiral over the upper hemisphere at 0.5 m, looking at the origin."""
    from pgpose.data.synth.cameras import look_at

    out = []
    for a, e in zip(np.linspace(0, 4 * math.pi, n), np.linspace(0.3, 1.2, n), strict=True):
        out.append(look_at(0.5 * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)]), np.zeros(3)))
    return np.stack(out)


TINY = CorrNetConfig(size=32, width=4, bank_views=6, pool_size=6, iterations=2, batch_size=3, val_views=3,
                     sym_steps=4, threads=1, max_seconds=0, members=1)


@pytest.fixture(scope="module")
def gaussians() -> GaussianModel:
    return box_gaussians()


@pytest.fixture(scope="module")
def bank(gaussians):
    K, T = sample_views(ref_poses(), BOX, 6, 64, np.random.default_rng(0), small_fraction=0.0)
    return render_bank(gaussians, BOX, K, T, 64)


@pytest.fixture(scope="module")
def tiny_weights(gaussians):
    return train_corrnet(gaussians, BOX, ref_poses(), False, TINY, seed=0)


def _record(tmp_path, gaussians, extras=None):
    meta = RecordMeta(object_name="box", variant={}, seed=0, source="test", intrinsics=np.eye(3), box3d=BOX,
                      diameter=float(np.linalg.norm(2 * HALF)))
    return write_record(tmp_path / "rec", meta, gaussians, extras=extras)


# -- data synthesis ---------------------------------------------------------------------------

def test_bank_targets_consistent(bank):
    obj = bank.alpha > 230
    assert bank.rgb.shape == (6, 64, 64, 3) and bank.coords.shape == (6, 64, 64, 3)
    c = bank.coords.astype(np.float64)[obj]
    # inside the normalised box; splats overhanging the box edges by ~1 sigma may leave it slightly
    assert np.median(np.abs(c).max(1)) < 1.01 and np.quantile(np.abs(c).max(1), 0.95) < 1.2
    assert np.all(bank.coords[bank.alpha == 0] == 0)
    # every coordinate target projects onto its own pixel centre (continuous convention)
    for k in range(len(bank)):
        ii, jj = np.nonzero(bank.alpha[k] > 230)
        X = bank.coords[k][ii, jj].astype(np.float64) * HALF
        pc = X @ bank.T[k][:3, :3].T + bank.T[k][:3, 3]
        uv = pc @ bank.K[k].T.astype(np.float64)
        uv = uv[:, :2] / uv[:, 2:]
        err = np.abs(uv - np.stack([jj + 0.5, ii + 0.5], 1))
        assert np.median(err) < 0.05 and err.max() < 0.1


def _reference_frames(gaussians, n=3, size=96):
    """Renders of the box at reference poses, standing in for real frames (image, mask, K, T)."""
    K = np.array([[300.0, 0.0, size / 2 + 3], [0.0, 300.0, size / 2 - 2], [0.0, 0.0, 1.0]])
    T = ref_poses()[:n]
    b = render_bank(gaussians, BOX, np.repeat(K[None], n, 0), T, size)
    return list(b.rgb), [a > 127 for a in b.alpha], np.repeat(K[None], n, 0), T


def test_reference_crops_line_up_with_their_renders(gaussians):
    images, masks, K, T = _reference_frames(gaussians)
    b = reference_bank(gaussians, BOX, images, masks, K, T, 2, 64, np.random.default_rng(0), roll_deg=30.0)
    r = render_bank(gaussians, BOX, b.K.astype(np.float64), b.T.astype(np.float64), 64)
    assert len(b) == 6 and b.rgb.shape == (6, 64, 64, 3)
    # the warped frame is the render at the crop's (K', T'): same silhouette, same colours
    for k in range(len(b)):
        inside = r.alpha[k] > 250
        a, c = b.alpha[k] > 127, r.alpha[k] > 127
        assert (a & c).sum() / (a | c).sum() > 0.88  # small crops: the two soft borders lose about a pixel
        diff = np.abs(b.rgb[k].astype(int) - r.rgb[k].astype(int))[cv2_erode(inside)]
        assert np.median(diff) < 8
    # alpha never exceeds the rendered one, so no coordinate target lies where the Gaussians see nothing
    assert np.all(b.alpha <= r.alpha)
    np.testing.assert_allclose(b.coords.astype(np.float32), r.coords.astype(np.float32), atol=2e-3)  # K stored as float32


def cv2_erode(m):
    return cv2.erode(m.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0


def test_reference_crop_views_are_rolled_cameras():
    K = np.array([[300.0, 0.0, 50.0], [0.0, 300.0, 45.0], [0.0, 0.0, 1.0]])
    T = ref_poses()[5]
    H, Kn, Tn = reference_crop_views(K, T, BOX, 4, 64, np.random.default_rng(1), roll_deg=20.0)
    X = BOX @ T[:3, :3].T + T[:3, 3]
    for k in range(4):
        a = X @ K.T
        a = a / a[:, 2:]
        moved = a @ H[k].T
        moved = moved[:, :2] / moved[:, 2:]
        b = (BOX @ Tn[k][:3, :3].T + Tn[k][:3, 3]) @ Kn[k].T
        np.testing.assert_allclose(moved, b[:, :2] / b[:, 2:], atol=1e-9)
        side = np.ptp(b[:, :2] / b[:, 2:], axis=0).max()
        assert 0.45 * 64 < side < 0.95 * 64
        np.testing.assert_allclose(Tn[k][:3, :3] @ Tn[k][:3, :3].T, np.eye(3), atol=1e-12)


def test_reference_bank_checks_and_concat(gaussians, bank):
    images, masks, K, T = _reference_frames(gaussians, n=2)
    with pytest.raises(ShapeError, match="2 images, 1 masks"):
        reference_bank(gaussians, BOX, images, masks[:1], K, T, 1, 32, np.random.default_rng(0))
    with pytest.raises(ShapeError, match="mask 0"):
        reference_bank(gaussians, BOX, images, [m[:10] for m in masks], K, T, 1, 64, np.random.default_rng(0))
    both = concat_banks(bank, bank)
    assert len(both) == 2 * len(bank) and np.array_equal(both.coords[len(bank):], bank.coords)


def test_training_with_reference_crops(gaussians):
    images, masks, K, T = _reference_frames(gaussians, n=2, size=48)
    cfg = CorrNetConfig(**{**TINY.__dict__, "reference_crops": 2})
    _, stats = train_corrnet(gaussians, BOX, T, False, cfg, seed=0, references=(images, masks, K))
    assert stats["reference_entries"] == 4 and stats["bank_entries"] == TINY.bank_views + 4


def test_views_fill_the_crop(gaussians):
    K, T = sample_views(ref_poses(), BOX, 20, 64, np.random.default_rng(1), small_fraction=0.0)
    b = render_bank(gaussians, BOX, K, T, 64)
    fill = np.array([max(np.ptp(np.nonzero(a > 128)[0]), np.ptp(np.nonzero(a > 128)[1])) / 64 for a in b.alpha])
    assert 0.4 < np.median(fill) < 0.95


def test_batch_occluders_remove_targets(bank):
    pool = background_pool(64, 8, np.random.default_rng(0))
    b = make_batch(bank, np.arange(6), pool, np.random.default_rng(3), occlude_p=1.0)
    assert b["image"].shape == (6, 3, 64, 64) and b["mask"].shape == (6, 64, 64)
    assert 0 <= float(b["image"].min()) and float(b["image"].max()) <= 1
    occ = b["occluder"]
    assert occ.any()
    assert not (b["mask"].bool() & occ).any()
    assert torch.all(b["coords"][(b["mask"] == 0)[:, None].expand(-1, 3, -1, -1)] == 0)
    alpha = torch.from_numpy(bank.alpha[np.arange(6)]) > 127
    assert torch.equal(b["mask"].bool() | occ & alpha, alpha)


def test_dead_leaves_clutter_takes_the_palette():
    palette = np.array([[0.9, 0.1, 0.1]], np.float32)
    a = dead_leaves(48, np.random.default_rng(4), palette, palette_p=1.0)
    assert a.shape == (48, 48, 3) and a.dtype == np.float32 and 0 <= a.min() and a.max() <= 1
    # every shape's colour (or the start of its shading ramp) is the palette colour, jittered
    near = np.linalg.norm(a - palette[0], axis=-1) < 0.2
    assert near.mean() > 0.4
    b = dead_leaves(48, np.random.default_rng(4), palette, palette_p=0.0)
    assert (np.linalg.norm(b - palette[0], axis=-1) < 0.2).mean() < near.mean()
    assert np.array_equal(a, dead_leaves(48, np.random.default_rng(4), palette, palette_p=1.0))  # seeded
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 10  # many shapes, not one flat tile


def test_background_pool_mixes_clutter(bank):
    palette = object_palette(bank, np.random.default_rng(0), n=16)
    assert palette.shape == (16, 3) and 0 <= palette.min() and palette.max() <= 1
    opaque = bank.rgb[bank.alpha > 200].astype(np.float32) / 255
    assert all(np.abs(opaque - c).sum(1).min() < 1e-6 for c in palette)  # colours of the object's pixels
    pool = background_pool(32, 6, np.random.default_rng(1), photo_fraction=0.0, clutter_fraction=1.0, palette=palette)
    assert pool.shape == (6, 3, 32, 32)
    # without clutter the pool is what it was before the clutter existed (same draws)
    assert torch.equal(background_pool(32, 6, np.random.default_rng(1)),
                       background_pool(32, 6, np.random.default_rng(1), clutter_fraction=0.0, palette=palette))
    empty = object_palette(dataclasses.replace(bank, alpha=np.zeros_like(bank.alpha)), np.random.default_rng(0))
    assert empty.shape == (0, 3)
    with pytest.raises(ConfigError, match="clutter_fraction"):
        train_corrnet(None, BOX, ref_poses(), False, CorrNetConfig(**{**TINY.__dict__, "clutter_fraction": 0.7}), seed=0)


def test_relighting_changes_appearance_not_targets(bank):
    pool = background_pool(64, 8, np.random.default_rng(0))
    a = make_batch(bank, np.arange(6), pool, np.random.default_rng(5), relight_p=0.0, occlude_p=0.0, strength=0.0)
    b = make_batch(bank, np.arange(6), pool, np.random.default_rng(5), relight_p=1.0, occlude_p=0.0, strength=0.0)
    assert torch.equal(a["mask"], b["mask"]) and torch.equal(a["coords"], b["coords"])
    obj = a["mask"].bool()[:, None].expand(-1, 3, -1, -1)
    assert (a["image"][obj] - b["image"][obj]).abs().mean() > 0.02
    rgb = torch.from_numpy(bank.rgb[:2]).permute(0, 3, 1, 2).float() / 255
    out = relight(rgb, torch.zeros(2, 3, 64, 64), np.random.default_rng(0))
    assert torch.allclose(out, rgb)  # no normal -> untouched (background)


# -- network, losses, symmetry ----------------------------------------------------------------

def test_network_shapes():
    net = CorrNet(8).eval()
    out = net(torch.rand(2, 3, 64, 96))
    assert out["mask"].shape == (2, 32, 48) and out["coords"].shape == (2, 3, 32, 48) and out["log_scale"].shape == (2, 32, 48)
    with pytest.raises(ShapeError):
        net(torch.rand(1, 3, 60, 64))


def test_symmetry_axis_rule():
    assert symmetry_axis(BOX) == 2  # no equal pair -> z
    lo, hi = np.array([-0.1, -0.03, -0.03]), np.array([0.1, 0.03, 0.03])
    tube = np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i, j, k in product((0, 1), repeat=3)])
    assert symmetry_axis(tube) == 0
    can = tube[:, [1, 2, 0]]
    assert symmetry_axis(can) == 2


@pytest.mark.parametrize("choose_stride", [1, 2])
def test_symmetric_loss_invariant_to_axis_rotation(choose_stride):
    g = torch.Generator().manual_seed(0)
    target = torch.rand(2, 3, 8, 8, generator=g) * 2 - 1
    valid = torch.ones(2, 8, 8)
    scale = torch.tensor(HALF, dtype=torch.float32)
    rots = axis_rotations(2, 12)
    rotated = symmetric_targets(target, rots, scale)[5]  # 150 degrees about z
    ls = torch.zeros(2, 8, 8)
    base, _ = coord_loss(target, ls, target, valid, rots, scale, choose_stride)
    sym, _ = coord_loss(rotated, ls, target, valid, rots, scale, choose_stride)
    plain, _ = coord_loss(rotated, ls, target, valid)
    assert float(sym) == pytest.approx(float(base), abs=1e-5)
    assert float(plain) > float(base) + 0.1
    # with noise on the prediction, the equivalent chosen on a quarter of the pixels is the one
    # chosen on all of them
    noisy = rotated + 0.05 * torch.randn(rotated.shape, generator=g)
    full, _ = coord_loss(noisy, ls, target, valid, rots, scale, 1)
    assert float(coord_loss(noisy, ls, target, valid, rots, scale, choose_stride)[0]) == pytest.approx(float(full), abs=1e-6)


def test_downsample_targets():
    mask = torch.zeros(1, 4, 4)
    mask[0, :2, :2] = 1
    mask[0, 2, 2] = 1
    coords = torch.ones(1, 3, 4, 4) * mask[:, None]
    m, c, v = downsample_targets(mask, coords, 2)
    assert m.tolist() == [[[1.0, 0.0], [0.0, 0.0]]] and v.tolist() == [[[1.0, 0.0], [0.0, 0.0]]]
    assert torch.allclose(c[0, :, 0, 0], torch.ones(3))


# -- training, record I/O, the source and the segmenter ---------------------------------------

def test_training_is_deterministic(gaussians, tiny_weights):
    again, _ = train_corrnet(gaussians, BOX, ref_poses(), False, TINY, seed=0)
    other, _ = train_corrnet(gaussians, BOX, ref_poses(), False, TINY, seed=1)
    w0 = tiny_weights[0]["state_dict"]
    assert all(torch.equal(w0[k], again["state_dict"][k]) for k in w0)
    assert not all(torch.equal(w0[k], other["state_dict"][k]) for k in w0)
    stats = tiny_weights[1]
    assert stats["iterations"] == 2 and 0 <= stats["val_mask_iou"] <= 1


@pytest.mark.parametrize("symmetric", [False, True])
def test_training_an_ensemble(gaussians, tiny_weights, symmetric):
    cfg = dataclasses.replace(TINY, members=2)
    weights, stats = train_corrnet(gaussians, BOX, ref_poses(), symmetric, cfg, seed=0)
    again, _ = train_corrnet(gaussians, BOX, ref_poses(), symmetric, cfg, seed=0)
    assert len(weights["members"]) == 1 and stats["members"] == 2 and len(stats["val_member_coord_l1"]) == 2
    first, second = weights["state_dict"], weights["members"][0]
    assert not all(torch.equal(first[k], second[k]) for k in first)  # other initial weights
    assert all(torch.equal(second[k], again["members"][0][k]) for k in second)  # the seed decides them
    if not symmetric:  # the first member is the network one member would have trained
        w0 = tiny_weights[0]["state_dict"]
        assert all(torch.equal(w0[k], first[k]) for k in w0) and "members" not in tiny_weights[0]
    model = CorrNetModel(weights)
    pred = model.predict(np.zeros((32, 32, 3), np.uint8))
    assert len(model.nets) == 2 and pred.coords.shape == (16, 16, 3) and np.isfinite(pred.log_scale).all()
    with pytest.raises(ConfigError, match="corrnet.members"):
        train_corrnet(gaussians, BOX, ref_poses(), False, dataclasses.replace(TINY, members=0), seed=0)


def test_auto_members_train_one_network_in_float32(gaussians, tiny_weights):
    cfg = dataclasses.replace(TINY, members="auto", precision="float32")
    weights, stats = train_corrnet(gaussians, BOX, ref_poses(), False, cfg, seed=0)
    assert stats["members"] == 1 and "members" not in weights and weights["config"]["members"] == "auto"
    if tiny_weights[1]["precision"] == "float32":  # the same network as members=1
        w0 = tiny_weights[0]["state_dict"]
        assert all(torch.equal(w0[k], weights["state_dict"][k]) for k in w0)


def test_members_auto_follows_the_precision():
    from pgpose.config import from_dict
    from pgpose.correspondences.learned.config import AUTO_MEMBERS, resolve_members

    assert CorrNetConfig().members == "auto"
    assert resolve_members("auto", "bfloat16") == 2 and resolve_members("auto", "float32") == 1
    assert AUTO_MEMBERS == {"bfloat16": 2, "float32": 1}
    assert resolve_members(3, "float32") == 3 and resolve_members("2", "bfloat16") == 2
    # from the command line: a count becomes an int, "auto" stays a string
    assert from_dict(CorrNetConfig, {"members": "2"}).members == 2
    assert from_dict(CorrNetConfig, {"members": "auto"}).members == "auto"
    for bad in (0, -1, "two", True, None):
        with pytest.raises(ConfigError, match="corrnet.members must be 'auto' or a count"):
            resolve_members(bad, "float32")


@pytest.mark.parametrize("precision", ["float32", "bfloat16"])
def test_training_precisions(gaussians, precision):
    import dataclasses

    cfg = dataclasses.replace(TINY, precision=precision)
    weights, stats = train_corrnet(gaussians, BOX, ref_poses(), False, cfg, seed=0)
    again, _ = train_corrnet(gaussians, BOX, ref_poses(), False, cfg, seed=0)
    assert stats["precision"] == precision and np.isfinite(stats["final"]["loss"])
    # master weights stay float32 whatever the arithmetic
    assert all(v.dtype in (torch.float32, torch.int64) for v in weights["state_dict"].values())
    assert all(torch.equal(v, again["state_dict"][k]) for k, v in weights["state_dict"].items())


def test_precision_resolution():
    from pgpose.correspondences.learned.precision import native_bfloat16, resolve_precision

    assert resolve_precision("auto") == ("bfloat16" if native_bfloat16() else "float32")
    assert resolve_precision("float32") == "float32"
    with pytest.raises(ConfigError, match="corrnet.precision must be one of"):
        resolve_precision("float16")


def test_attach_without_weights(tmp_path, gaussians):
    rec = _record(tmp_path, gaussians)
    with pytest.raises(RecordError, match="record built without the correspondence network"):
        LearnedCorrespondences().attach(rec)
    with pytest.raises(RecordError, match="rebuild"):
        LearnedSegmenter().attach(rec)


def test_correspond_in_input_pixels(tmp_path, gaussians, tiny_weights):
    rec = _record(tmp_path, gaussians, {"corrnet.pt": tiny_weights[0], "corrnet.json": tiny_weights[1]})
    src = LearnedCorrespondences()
    src.attach(rec)
    # an always-object network: constant mask logit, so every (eroded) pixel gives a point
    with torch.no_grad():
        src.model.net.head.weight.zero_()
        src.model.net.head.bias.copy_(torch.tensor([5.0, 0.1, 0.2, 0.3, 0.0]))
    image = np.random.default_rng(0).integers(0, 255, (60, 100, 3), dtype=np.uint8)
    c = src.correspond(image, np.eye(3))
    assert len(c) > 0 and c.pts2d.shape == (len(c), 2) and c.pts3d.shape == (len(c), 3)
    # output pixel centres of a 16x16 grid stretched over 100x60 input pixels
    gx, gy = (c.pts2d[:, 0] / (100 / 16) - 0.5), (c.pts2d[:, 1] / (60 / 16) - 0.5)
    assert np.allclose(gx, gx.round()) and np.allclose(gy, gy.round())
    assert c.pts2d[:, 0].min() > 0 and c.pts2d[:, 0].max() < 100 and c.pts2d[:, 1].max() < 60
    assert np.allclose(c.pts3d, src.model.centre + np.array([0.1, 0.2, 0.3]) * src.model.half, atol=1e-5)
    mask = np.zeros((60, 100), bool)
    mask[:, :50] = True
    cm = src.correspond(image, np.eye(3), mask)
    assert 0 < len(cm) < len(c) and cm.pts2d[:, 0].max() < 50
    with pytest.raises(ShapeError):
        src.correspond(image, np.eye(3), mask[:10])
    seg = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False))
    seg.model = src.model
    m, score = seg.segment(image)
    assert m.shape == (60, 100) and m.all() and 0.99 < score <= 1
    sharp = LearnedSegmenter()  # GrabCut on a uniform 'object everywhere' map keeps the network's mask
    sharp.model = src.model
    m2, _ = sharp.segment(image)
    assert m2.shape == (60, 100) and m2.sum() > 0
    box, score = seg.localize(np.zeros((120, 160, 3), np.uint8))
    assert box == (0.0, 0.0, 160.0, 120.0) and score > 0.99
    box2, score2, prob = seg.localize_map(np.zeros((120, 160, 3), np.uint8))
    assert (box2, score2) == (box, score) and prob.shape == (120, 160) and prob.min() > 0.99


def test_segment_blends_the_localisation_prior(tmp_path, gaussians, tiny_weights):
    rec = _record(tmp_path, gaussians, {"corrnet.pt": tiny_weights[0], "corrnet.json": tiny_weights[1]})
    seg = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False, prior_weight=0.5))
    seg.attach(rec)
    with torch.no_grad():  # an always-object network (probability ~0.993)
        seg.model.net.head.weight.zero_()
        seg.model.net.head.bias.copy_(torch.tensor([5.0, 0.1, 0.2, 0.3, 0.0]))
    image = np.random.default_rng(1).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    prior = np.ones((64, 96), np.float32)
    prior[:, :40] = 0.0  # the localisation saw no object on the left
    m, _ = seg.segment(image, prior)
    assert not m[:, :40].any() and m[:, 40:].all()
    assert seg.segment(image)[0].all()  # no prior: the crop's own mask
    with pytest.raises(ShapeError, match="prior"):
        seg.segment(image, prior[:10])
    with pytest.raises(ConfigError, match="prior_weight"):
        LearnedSegmenter(LearnedSegmenterConfig(prior_weight=1.5))


def _always_object(seg: LearnedSegmenter) -> LearnedSegmenter:
    with torch.no_grad():  # probability ~0.993 everywhere
        seg.model.net.head.weight.zero_()
        seg.model.net.head.bias.copy_(torch.tensor([5.0, 0.1, 0.2, 0.3, 0.0]))
    return seg


def test_segment_prior_band_drops_far_blobs(tmp_path, gaussians, tiny_weights):
    rec = _record(tmp_path, gaussians, {"corrnet.pt": tiny_weights[0], "corrnet.json": tiny_weights[1]})
    image = np.random.default_rng(2).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    prior = np.zeros((64, 96), np.float32)
    prior[16:48, 20:50] = 1.0  # the localisation's object; the crop's own pass calls everything object
    prior[:, 50:] = 0.4  # unsure there: the blend alone keeps it (0.7 * 0.993 + 0.3 * 0.4 > 0.7)
    banded = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False, prior_band=0.05))
    banded.attach(rec)
    _always_object(banded)
    m, _ = banded.segment(image, prior)
    assert m[16:48, 20:50].all()
    assert not m[:, 56:].any()  # farther than 0.05 * 96 px from the object: bounded by the prior
    assert m[20:40, 50:54].all()  # within the band: the blend decides
    loose = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False, prior_band=0.0))
    loose.model = banded.model
    assert loose.segment(image, prior)[0][:, 56:].all()
    with pytest.raises(ConfigError, match="prior_band"):
        LearnedSegmenter(LearnedSegmenterConfig(prior_band=-1.0))
    with pytest.raises(ConfigError, match="grabcut_bg"):
        LearnedSegmenter(LearnedSegmenterConfig(grabcut_bg=0.99))


def test_segment_falls_back_to_the_prior_where_the_crop_collapses(tmp_path, gaussians, tiny_weights):
    rec = _record(tmp_path, gaussians, {"corrnet.pt": tiny_weights[0], "corrnet.json": tiny_weights[1]})
    seg = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False))
    seg.attach(rec)
    with torch.no_grad():  # a network that sees no object (probability ~0.007)
        seg.model.net.head.weight.zero_()
        seg.model.net.head.bias.copy_(torch.tensor([-5.0, 0.1, 0.2, 0.3, 0.0]))
    image = np.random.default_rng(4).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    prior = np.zeros((64, 96), np.float32)
    prior[10:50, 20:60] = 0.95  # the localisation saw the object; the blend alone (0.29) loses it
    m, score = seg.segment(image, prior)
    assert m[10:50, 20:60].all() and m.sum() == 40 * 40 and score > 0.9
    seg.cfg.prior_collapse = 0.0
    assert not seg.segment(image, prior)[0].any()
    with pytest.raises(ConfigError, match="prior_collapse"):
        LearnedSegmenter(LearnedSegmenterConfig(prior_collapse=2.0))


def test_segment_grabcut_on_the_detail_image(tmp_path, gaussians, tiny_weights):
    """With a sharper copy of the crop, GrabCut cuts on it and its mask is averaged back down."""
    rec = _record(tmp_path, gaussians, {"corrnet.pt": tiny_weights[0], "corrnet.json": tiny_weights[1]})
    seg = LearnedSegmenter(LearnedSegmenterConfig(prior_weight=1.0, prior_band=0.0))  # the prior is the map
    seg.attach(rec)
    _always_object(seg)
    rng = np.random.default_rng(3)
    big = rng.integers(0, 60, (128, 128, 3)).astype(np.uint8)
    big[32:96, 32:80] = (200, 60, 60)  # the object's body
    big[60:64, 80:112] = (200, 60, 60)  # and a thin bar the network is unsure of
    small = cv2.resize(big, (64, 64), interpolation=cv2.INTER_AREA)
    prior = np.zeros((64, 64), np.float32)
    prior[14:50, 14:42] = 1.0
    prior[29:33, 40:58] = 0.5
    hi, _ = seg.segment(small, prior, big)
    c = seg.cfg
    ref, _ = grabcut_refine(big, cv2.resize(prior, (128, 128), interpolation=cv2.INTER_LINEAR), c.threshold,
                            c.grabcut_fg, c.grabcut_bg, ring=4, min_agreement=c.grabcut_agreement)
    assert np.array_equal(hi, cv2.resize(ref.astype(np.float32), (64, 64), interpolation=cv2.INTER_AREA) > 0.5)
    assert hi[17:47, 17:39].all() and hi[30:32, 44:56].all() and not hi[:8].any()
    seg.cfg.detail_scale = 1  # off: the detail image is ignored
    lo, _ = seg.segment(small, prior, big)
    assert np.array_equal(lo, seg.segment(small, prior)[0])
    seg.cfg.detail_scale = 2
    with pytest.raises(ShapeError, match="detail"):
        seg.segment(small, prior, big[:, :100])
    with pytest.raises(ShapeError, match="detail"):
        seg.segment(small, prior, small)


def test_registered():
    from pgpose import registry
    from pgpose.build import stages

    assert registry.has("correspondence", "learned")
    assert "corrnet" in stages()


@pytest.mark.slow
def test_end_to_end_pnp_on_render(gaussians):
    """A short training on the coloured box gives a PnP pose near the truth on a new render.

    The budget is far below a real build's, so the bar is "near" (rotation < 20 deg, translation
    < 3 cm), which still catches any pixel-convention, normalisation or frame error (those give
    gross poses)."""
    import cv2

    from pgpose.eval.metrics import pose_errors
    from pgpose.render import rasterize

    cfg = CorrNetConfig(size=64, width=12, bank_views=150, pool_size=32, iterations=400, batch_size=8, roll_deg=20,
                        small_fraction=0.0, occlude_p=0.0, relight_p=0.5, threads=1, max_seconds=0, members=1)
    weights, stats = train_corrnet(gaussians, BOX, ref_poses(), False, cfg, seed=0)
    model = CorrNetModel(weights)
    src = LearnedCorrespondences()
    src.model = model
    K, T = sample_views(ref_poses(), BOX, 4, 96, np.random.default_rng(99), small_fraction=0.0, roll_deg=10)
    good = 0
    for k in range(4):
        g = gaussians
        out = rasterize(g.means, g.unit_quats, g.scales, g.opacities, g.sh, torch.tensor(K[k], dtype=torch.float32),
                        torch.tensor(T[k], dtype=torch.float32), 96, 96, background=torch.tensor([0.5, 0.5, 0.5]))
        img = (out["rgb"].clamp(0, 1).numpy() * 255).astype(np.uint8)
        c = src.correspond(img, K[k])
        ok, rvec, tvec, inl = cv2.solvePnPRansac(c.pts3d, c.pts2d, K[k], None, reprojectionError=4.0)
        if not ok:
            continue
        Te = np.eye(4)
        Te[:3, :3], Te[:3, 3] = cv2.Rodrigues(rvec)[0], tvec[:, 0]
        e = pose_errors(Te, T[k], BOX, K[k], float(np.linalg.norm(2 * HALF)), False)
        good += e["re_deg"] < 20 and e["te_cm"] < 3
    assert good >= 3, stats


def test_background_photos_are_the_same_in_every_process() -> None:
    """The training backgrounds (hence the weights) must not depend on the process: a photo
    generated at random (skimage's binary_blobs) is seeded."""
    import subprocess
    import sys

    code = ("import hashlib, numpy as np; from pgpose.correspondences.learned.augment import _photo, TRAIN_PHOTOS; "
            "print(hashlib.md5(b''.join(np.ascontiguousarray(_photo(n)).tobytes() for n in TRAIN_PHOTOS)).hexdigest())")
    runs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout for _ in range(2)}
    assert len(runs) == 1


def test_the_schedule_follows_steps_or_time_whichever_is_further() -> None:
    from pgpose.correspondences.learned.train import cosine_factor, schedule_progress

    assert schedule_progress(50, 100, 1.0, 0.0) == 0.5  # no cap: steps alone
    assert schedule_progress(50, 100, 10.0, 100.0) == 0.5  # the steps lead: the time does not matter
    assert schedule_progress(0, 100, 4.0, 100.0) == 0.0  # the first steps' jitter does not count
    assert schedule_progress(50, 100, 52.0, 100.0) == 0.5  # nor a time share within the slack of the steps'
    assert schedule_progress(50, 100, 81.0, 100.0) == pytest.approx(0.8)  # a slow machine: time leads
    assert schedule_progress(50, 100, 100.0, 100.0) == 1.0 and schedule_progress(50, 100, 150.0, 100.0) == 1.0
    assert cosine_factor(0.0) == pytest.approx(1.0) and cosine_factor(1.0) == pytest.approx(0.05)
    assert cosine_factor(0.5) == pytest.approx(0.525) and cosine_factor(2.0) == pytest.approx(0.05)


def test_a_capped_training_ends_with_the_rate_decayed(gaussians, monkeypatch) -> None:
    import pgpose.correspondences.learned.train as train

    rates = []
    step = torch.optim.Adam.step

    def spy(self, *a, **k):
        rates.append(self.param_groups[0]["lr"])
        return step(self, *a, **k)

    monkeypatch.setattr(torch.optim.Adam, "step", spy)
    clock = iter(np.arange(0.0, 1e4, 1.0))  # every reading of the clock one second later
    monkeypatch.setattr(train.time, "perf_counter", lambda: float(next(clock)))
    cfg = dataclasses.replace(TINY, iterations=100, max_seconds=6.0)
    _, stats = train_corrnet(gaussians, BOX, ref_poses(), False, cfg, seed=0)
    assert stats["stopped_early"] and stats["iterations"] < 10 and stats["time_scheduled_steps"] == stats["iterations"]
    assert rates[-1] < 0.3 * cfg.lr  # by the last step the rate has come most of the way down
    monkeypatch.undo()
    _, free = train_corrnet(gaussians, BOX, ref_poses(), False, dataclasses.replace(TINY, iterations=3), seed=0)
    assert free["time_scheduled_steps"] == 0 and not free["stopped_early"]



def test_early_stop_note(tmp_path):
    import json

    from pgpose.correspondences.learned.stage import early_stop_note

    assert early_stop_note(tmp_path) is None  # a record without the network
    stats = {"iterations": 700, "iterations_planned": 1300, "iterations_per_second": 2.1, "stopped_early": True,
             "time_scheduled_steps": 600, "members": 1}
    (tmp_path / "corrnet.json").write_text(json.dumps(stats))
    one = early_stop_note(tmp_path)
    assert "700 of 1300 steps" in one and "corrnet.max_seconds=0" in one and "corrnet.members=1" not in one
    (tmp_path / "corrnet.json").write_text(json.dumps({**stats, "members": 2}))
    two = early_stop_note(tmp_path)
    assert "2 correspondence networks" in two and "corrnet.members=1" in two
    (tmp_path / "corrnet.json").write_text(json.dumps({**stats, "stopped_early": False, "time_scheduled_steps": 0}))
    assert early_stop_note(tmp_path) is None


def test_training_summary(tmp_path):
    import json

    from pgpose.correspondences.learned.stage import training_summary

    assert training_summary(tmp_path) is None
    stats = {"iterations": 1300, "iterations_planned": 1300, "iterations_per_second": 4.74, "members": 1,
             "precision": "float32", "val_coord_l1": 0.2871, "val_mask_iou": 0.917}
    (tmp_path / "corrnet.json").write_text(json.dumps(stats))
    line = training_summary(tmp_path)
    assert line.startswith("correspondence network: 1 (float32)") and "1300 of 1300 steps at 4.7 steps/s" in line
    assert "L1 0.287" in line and "IoU 0.92" in line
    (tmp_path / "corrnet.json").write_text(json.dumps({**stats, "members": 2, "precision": "bfloat16"}))
    assert training_summary(tmp_path).startswith("correspondence networks: 2 (bfloat16)")


class _RedIsObject:
    """A stand-in network: the object probability of a pixel is its red channel (at stride 2)."""

    def predict(self, image, size=None):
        from types import SimpleNamespace

        w, h = size or (128, 128)
        small = cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        return SimpleNamespace(prob=small[..., 0].astype(np.float32) / 255.0)


def test_localisation_verifies_its_candidates_on_their_crops():
    """A large faint decoy outweighs a small sure object at the coarse pass; with candidates=3
    (in a frame that counts as a full one) the crops are segmented again and the object, whose
    crop mask is surer, wins."""
    frame = np.zeros((240, 320, 3), np.uint8)
    frame[20:140, 20:140, 0] = 195  # decoy: probability 0.76, mass 120^2 * 0.76
    frame[160:210, 230:280, 0] = 255  # object: probability 1.0, mass 50^2
    boxes = {}
    for k in (1, 3):
        seg = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False, scales=(320,), candidates=k, prior_weight=0.0,
                                                      candidates_max_side=1.0))
        seg.model = _RedIsObject()
        boxes[k], score, _ = seg.localize_map(frame)
        assert score > 0.7
    assert 10 <= boxes[1][0] <= 30 and 130 <= boxes[1][2] <= 150  # the decoy
    assert 220 <= boxes[3][0] <= 240 and 270 <= boxes[3][2] <= 290 and 150 <= boxes[3][1] <= 170  # the object


class _GreenIsObjectWhenFine(_RedIsObject):
    """As :class:`_RedIsObject`, and green counts as object too where the network sees the frame
    at 200 px or more: clutter that only the finer scales call object."""

    def predict(self, image, size=None):
        from types import SimpleNamespace

        w, h = size or (128, 128)
        small = cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
        prob = small[..., 0] + (small[..., 1] if w >= 200 else 0.0)
        return SimpleNamespace(prob=np.clip(prob, 0.0, 1.0))


def test_localisation_tries_the_detections_that_hold_across_scales():
    """Four clutter patches outweigh the object at the fine scale, and the coarse scale does not
    see them: the three strongest detections are clutter, the strongest across scales is the object."""
    frame = np.zeros((240, 320, 3), np.uint8)
    for y, x in ((10, 10), (10, 120), (10, 230), (120, 10)):
        frame[y:y + 60, x:x + 60, 1] = 230  # clutter: 0.9 at 320 px, nothing at 160 px
    frame[160:210, 230:280, 0] = 255  # the object: 1.0 at both
    boxes = {}
    for cross in (0, 3):
        seg = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False, scales=(160, 320), candidates=3, prior_weight=0.0,
                                                      candidates_max_side=1.0, cross_scale_candidates=cross))
        seg.model = _GreenIsObjectWhenFine()
        boxes[cross] = seg.localize_map(frame)[0]
    assert boxes[0][0] < 200 or boxes[0][1] < 100  # a clutter patch
    assert 220 <= boxes[3][0] <= 240 and 150 <= boxes[3][1] <= 170 and 270 <= boxes[3][2] <= 290  # the object
    with pytest.raises(ConfigError, match="cross_scale_candidates"):
        LearnedSegmenter(LearnedSegmenterConfig(cross_scale_candidates=-1))


def test_localisation_tries_candidates_only_in_a_full_frame():
    """Where the strongest detection fills much of the image (a crop of the object), it is the
    object and the other candidates are not tried; ``candidates_max_side=1`` tries them always."""
    frame = np.zeros((240, 320, 3), np.uint8)
    frame[20:200, 20:200, 0] = 195  # strongest detection, 180 / 320 = 0.56 of the longer side
    frame[170:220, 250:300, 0] = 255  # a small sure blob beside it
    found = {}
    for gate in (0.45, 1.0):
        seg = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False, scales=(320,), candidates=3,
                                                      prior_weight=0.0, candidates_max_side=gate))
        seg.model = _RedIsObject()
        kept, full_frame = seg.detections(frame)
        assert full_frame == (gate == 1.0)
        assert len(kept) == (2 if full_frame else 1)
        found[gate], _, _ = seg.localize_map(frame)
    assert found[0.45][0] <= 30 and found[0.45][2] >= 190  # the large detection
    assert found[1.0][0] >= 240  # the surer small blob, tried as a candidate


def test_localisation_with_one_candidate_ignores_the_gate():
    """``candidates=1`` refines the strongest detection whatever the frame (the earlier default)."""
    frame = np.zeros((240, 320, 3), np.uint8)
    frame[20:140, 20:140, 0] = 195
    frame[160:210, 230:280, 0] = 255
    boxes = []
    for gate in (0.0, 0.45, 1.0):
        seg = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False, scales=(320,), candidates=1,
                                                      prior_weight=0.0, candidates_max_side=gate))
        seg.model = _RedIsObject()
        boxes.append(seg.localize_map(frame)[0])
    assert boxes[0] == boxes[1] == boxes[2] and boxes[0][0] <= 30


def test_reference_zoom_from_the_record_meta():
    from types import SimpleNamespace

    from pgpose.correspondences.learned.segmenter import reference_zoom
    from pgpose.geometry.camera import image_zoom

    K = np.array([[300.0, 0, 128], [0, 310.0, 128], [0, 0, 1]])
    assert image_zoom(K, (256, 200)) == pytest.approx(305.0 / 256)
    rec = SimpleNamespace(meta=SimpleNamespace(intrinsics=K, info={"image_size": [256, 256]}))
    assert reference_zoom(rec) == pytest.approx(305.0 / 256)
    for info in ({}, {"image_size": [0, 256]}, {"image_size": "256"}, {"image_size": ["a", 2]}):
        assert reference_zoom(SimpleNamespace(meta=SimpleNamespace(intrinsics=K, info=info))) is None
    assert reference_zoom(SimpleNamespace(meta=SimpleNamespace(intrinsics=None, info={"image_size": [256, 256]}))) is None


def test_reference_zoom_prefers_the_build_time_median():
    from types import SimpleNamespace

    from pgpose.correspondences.learned.segmenter import reference_zoom

    K = np.array([[300.0, 0, 128], [0, 310.0, 128], [0, 0, 1]])  # the first frame's: 305 / 256
    info = {"image_size": [256, 256], "reference_zoom": 2.5}
    assert reference_zoom(SimpleNamespace(meta=SimpleNamespace(intrinsics=K, info=info))) == 2.5
    for bad in (None, 0.0, -1.0, float("nan"), "2.5", True):  # unusable: the first frame's zoom instead
        info = {"image_size": [256, 256], "reference_zoom": bad}
        assert reference_zoom(SimpleNamespace(meta=SimpleNamespace(intrinsics=K, info=info))) == pytest.approx(305.0 / 256)


def test_median_zoom_reads_each_frames_size_off_its_mask():
    from types import SimpleNamespace

    from pgpose.build import median_zoom

    def frame(f):
        return SimpleNamespace(K=np.diag([f, f, 1.0]))

    frames = [frame(200.0), frame(400.0), frame(900.0)]
    masks = [np.zeros((100, 200), bool), np.zeros((200, 100), bool), np.zeros((300, 300), bool)]
    assert median_zoom(frames, masks) == pytest.approx(2.0)  # zooms 1, 2, 3
    with pytest.raises(ValueError):
        median_zoom(frames, masks[:2])


def test_a_wide_frame_tries_candidates_whatever_its_strongest_detection():
    """A frame whose K sees the object far smaller than the reference frames do is a full frame
    even where a large patch of clutter is its strongest detection; a crop's K, or no K, leaves
    the detection's size to tell."""
    frame = np.zeros((240, 320, 3), np.uint8)
    frame[20:200, 20:200, 0] = 195  # a large faint patch, 0.56 of the longer side
    frame[170:220, 250:300, 0] = 255  # the object: small and sure
    seg = LearnedSegmenter(LearnedSegmenterConfig(grabcut=False, scales=(320,), candidates=3, prior_weight=0.0))
    seg.model = _RedIsObject()
    seg.reference_zoom = 1.2  # reference crops: f / longer side
    crop_K = np.array([[1.1 * 320, 0, 160], [0, 1.1 * 320, 120], [0, 0, 1]])
    wide_K = np.array([[0.4 * 320, 0, 160], [0, 0.4 * 320, 120], [0, 0, 1]])
    assert seg.is_full_frame((320, 240), wide_K, (20, 20, 200, 200))
    assert not seg.is_full_frame((320, 240), crop_K, (20, 20, 200, 200))
    assert not seg.is_full_frame((320, 240), None, (20, 20, 200, 200))
    assert seg.is_full_frame((320, 240), crop_K, (20, 20, 80, 80))  # small strongest detection
    assert seg.is_full_frame((320, 240), crop_K, None)  # nothing found
    assert seg.localize_map(frame, wide_K)[0][0] >= 240  # the sure object wins its crop check
    assert seg.localize_map(frame, crop_K)[0][0] <= 30  # a crop: the strongest detection
    seg.reference_zoom = None  # a record without its reference camera: only the detection tells
    assert not seg.is_full_frame((320, 240), wide_K, (20, 20, 200, 200))
    with pytest.raises(ConfigError, match="candidates_max_zoom"):
        LearnedSegmenterConfig(candidates_max_zoom=-1.0).check()
