"""The failure benchmark's measurements of a frame (``benchmarks/failures.py``)."""

from __future__ import annotations

import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def bench(benchmark_module):
    return benchmark_module("failures")


def _row(**kw):
    row = {"hidden": 0.0, "learned_mask_iou": 0.97, "distance_ratio": 1.0, "rotation_deg": 10.0,
           "truth_relit": 0.15, "estimate_relit": 0.2}
    row.update(kw)
    return row


def test_each_label_has_its_condition(bench) -> None:
    args = (0.05, 0.9, 0.05, 0.15)
    assert bench.labels(_row(), *args) == []
    assert bench.labels(_row(hidden=0.2), *args) == ["occluded"]
    assert bench.labels(_row(learned_mask_iou=0.8), *args) == ["mask"]
    assert bench.labels(_row(distance_ratio=0.9), *args) == ["distance"]
    assert bench.labels(_row(distance_ratio=1.06), *args) == ["distance"]
    assert bench.labels(_row(rotation_deg=170.0), *args) == ["flip"]
    assert bench.labels(_row(estimate_relit=0.6), *args) == ["reachable"]
    assert bench.labels(_row(hidden=0.3, estimate_relit=0.6), *args) == ["occluded", "reachable"]
    # reachable is judged on the learned mask's scores where there are some
    assert bench.labels(_row(estimate_relit=0.6, truth_relit_learned=0.8, estimate_relit_learned=0.85), *args) == []
    assert bench.labels(_row(truth_relit_learned=0.2, estimate_relit_learned=0.5), *args) == ["reachable"]
    # a frame without an estimate or a learned mask (NaN) carries none of those labels
    assert bench.labels(_row(learned_mask_iou=float("nan"), distance_ratio=float("nan"),
                             estimate_relit=float("nan")), *args) == []


def test_hidden_fraction_and_distance_ratio(bench) -> None:
    sil = np.zeros((10, 10), bool)
    sil[2:8, 2:8] = True  # 36 px
    mask = sil.copy()
    mask[2:5, 2:8] = False  # an occluder over the top half
    assert bench.hidden_fraction(sil, mask) == pytest.approx(0.5)
    assert bench.hidden_fraction(sil, sil) == 0.0
    assert np.isnan(bench.hidden_fraction(None, mask))
    T = np.eye(4)
    T[2, 3] = 0.8
    near = T.copy()
    near[2, 3] = 0.6
    assert bench.distance_ratio(near, T) == pytest.approx(0.75)
    assert np.isnan(bench.distance_ratio(None, T))


def test_the_truth_scores_better_than_a_wrong_pose(bench, tmp_path) -> None:
    """On a toy box rendered at a pose, that pose's silhouette fits the render's mask and its
    shading is explained; a pose moved by a third of the box and turned does worse."""
    import torch

    from pgpose.geometry.so3 import so3_exp
    from pgpose.initializers.verify import SilhouetteScorer
    from pgpose.pose.toy import render_view, write_toy_record
    from pgpose.templates import TemplatesConfig, load_templates

    rec = write_toy_record(tmp_path / "toybox", per_metre=300.0, templates=TemplatesConfig(count=24, size=64))
    T = load_templates(rec).T_cam_obj[9].copy()
    K = np.array([[300.0, 0, 64.0], [0, 300.0, 64.0], [0, 0, 1]])
    image, mask = render_view(rec.gaussians, K, T, 128, 128)
    scorer = SilhouetteScorer(size=64)
    scorer.attach(rec.gaussians)
    wrong = T.copy()
    wrong[:3, :3] = T[:3, :3] @ so3_exp(torch.tensor([0.0, 0.0, 0.6], dtype=torch.float64)).numpy()
    wrong[0, 3] += 0.3 * float(rec.meta.diameter)
    truth, est = bench.pose_scores(scorer, T, K, image, mask), bench.pose_scores(scorer, wrong, K, image, mask)
    assert truth["iou"] > 0.9 > est["iou"]
    assert truth["relit"] < 0.2 and truth["relit"] < est["relit"]
    assert all(np.isnan(v) for v in bench.pose_scores(scorer, None, K, image, mask).values())


def test_journal_rows_are_chosen_and_full_frames_refused(bench, tmp_path) -> None:
    rows = [{"image": "/d/box/box-2/color/0.png", "refined": {"adds_0.1d": True}, "init": {"adds_0.1d": False}},
            {"image": "/d/box/box-2/color/1.png", "refined": {"adds_0.1d": False}, "init": {"adds_0.1d": False}},
            {"image": "/d/box/box-2/color/2.png", "refined": None, "init": None}]  # not estimated
    j = tmp_path / "journal.jsonl"
    j.write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    assert [r["image"][-5] for r in bench.read_rows(j, "refined")] == ["1", "2"]
    assert [r["image"][-5] for r in bench.read_rows(j, "initial")] == ["0", "1", "2"]
    assert len(bench.read_rows(j, "all")) == 3
    j.write_text(json.dumps({**rows[0], "image": "/d/box/box-2/color_full/0.png"}) + "\n")
    with pytest.raises(SystemExit, match="full camera frame.*--images crops"):
        bench.read_rows(j, "refined")
    j.write_text("{not json\n")
    with pytest.raises(SystemExit, match="journal.jsonl:1: not a pgpose eval journal row"):
        bench.read_rows(j, "refined")


def test_tiles_and_sheet(bench) -> None:
    crop = np.full((40, 40, 3), 100, np.uint8)
    m = np.zeros((40, 40), bool)
    m[10:30, 10:30] = True
    t = m.copy()
    t[10:30, 25:30] = False
    tile = bench.frame_tile(crop, m, t, t, m, "box box-2/3  0.20 d\noccluded", size=64)
    assert tile.shape == (64, 64, 3) and tile.dtype == np.uint8
    assert tile[32, 44, 0] > tile[32, 44, 2]  # the learned mask alone: red
    sheet = bench.contact_sheet([tile] * 7, columns=3)
    assert sheet.shape == (3 * 64, 3 * 64, 3)
    assert sheet[-1, -1].sum() == 0  # the last row padded black
