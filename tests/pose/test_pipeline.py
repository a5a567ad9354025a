"""PosePipeline on crops and on full frames, statuses, overlays."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ConfigError
from pgpose.initializers.base import InitResult
from pgpose.pose import PosePipeline, cut, draw_pose, make_crop, mask_bbox, square_window, write_overlay
from pgpose.pose.settings import PipelineConfig
from pgpose.pose.toy import render_view
from pgpose.templates import load_templates

FAST = ["refiner.sizes=[64]", "refiner.iterations=[3]"]


def _rot_err(Ra, Rb) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1) / 2, -1, 1))))


@pytest.fixture(scope="module")
def frame(toy_record):
    """A 480x360 frame with the object small and off-centre, on a noisy background."""
    tpl = load_templates(toy_record)
    T = tpl.T_cam_obj[9].copy()
    T[:3, 3] += [0.04, -0.03, 0.25]  # farther and to the side
    K = np.array([[420.0, 0, 250.0], [0, 410.0, 170.0], [0, 0, 1]])
    bg = np.random.default_rng(0).integers(60, 120, (360, 480, 3)).astype(np.uint8)
    img, mask = render_view(toy_record.gaussians, K, T, 480, 360, background=bg)
    return img, mask, K, T


def test_crop_and_full_frame_give_the_same_pose(toy_record, frame) -> None:
    img, mask, K, T = frame
    bb = mask_bbox(mask)
    assert (bb[2] - bb[0]) < 480 / 4  # the object is small in the frame
    pipe = PosePipeline(toy_record, "pgs+retrieval+none", query_segmenter="dataset")
    full = pipe.estimate(img, K, mask)
    crop = make_crop(K, *square_window(bb, 0.4), 160)
    part = pipe.estimate(cut(img, crop), crop.K, cut(mask, crop))
    assert full.status == "ok" and part.status == "ok"
    assert _rot_err(full.T_cam_obj[:3, :3], part.T_cam_obj[:3, :3]) < 4.5  # two steps of the 2-degree search
    assert np.linalg.norm(full.T_cam_obj[:3, 3] - part.T_cam_obj[:3, 3]) < 0.01 * np.linalg.norm(T[:3, 3])
    assert _rot_err(full.T_cam_obj[:3, :3], T[:3, :3]) < 6.0  # and it is the right pose
    assert set(full.timings) >= {"segmentation", "crop", "init", "refine", "total"}
    x0, y0, x1, y1 = full.bbox
    assert x0 <= bb[0] and y0 <= bb[1] and x1 >= bb[2] and y1 >= bb[3]


def test_the_locator_gets_the_images_K(toy_record, frame) -> None:
    """Without a mask the query's K goes to the localisation (it tells a full frame from a crop)."""
    from pgpose.pose.query import Localisation

    img, mask, K, _ = frame
    pipe = PosePipeline(toy_record, "pgs+retrieval+none", query_segmenter="dataset")
    seen = []

    def locate(image, K_given=None):
        seen.append(K_given)
        return Localisation(mask_bbox(mask), None, 1.0, "stand-in")

    pipe.locator.locate = locate
    pipe.estimate(img, K)
    assert len(seen) == 1 and np.array_equal(seen[0], K)


def test_an_estimate_does_not_depend_on_the_ones_before(toy_record, frame) -> None:
    """The same image gives the same pose to the bit, whatever the pipeline (or another one on the
    same record) estimated before it."""
    img, mask, K, _ = frame
    T_other = load_templates(toy_record).T_cam_obj[3].copy()
    T_other[:3, 3] += [0.0, 0.0, 0.1]
    other, other_mask = render_view(toy_record.gaussians, K, T_other, 480, 360)
    alone = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST).estimate(img, K, mask)
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST)
    PosePipeline(toy_record, "no-refiner", query_segmenter="dataset").estimate(other, K, other_mask)
    pipe.estimate(other, K, other_mask)
    after = pipe.estimate(img, K, mask)
    assert np.array_equal(alone.T_init, after.T_init) and np.array_equal(alone.T_cam_obj, after.T_cam_obj)


def test_full_variant_reports_fallback_and_refiner(toy_record, frame) -> None:
    img, mask, K, _ = frame
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST)
    res = pipe.estimate(img, K, mask)
    d = res.to_dict()
    assert d["status"] == "ok" and np.asarray(d["T_cam_obj"]).shape == (4, 4)
    # how well the pose explains the crop: silhouette IoU with the mask, relit score
    assert set(d["quality"]) == {"silhouette_iou", "relit"}
    assert 0.5 < d["quality"]["silhouette_iou"] <= 1.0 and 0.0 <= d["quality"]["relit"] < 0.5
    assert d["initializer"]["name"] == "retrieval" and "learned" in d["initializer"]["fallback"]
    assert d["refiner"]["name"] == "gs" and d["refiner"]["iterations"] <= 3
    assert any("fell back" in n for n in d["notes"])


def test_statuses_without_object(toy_record, frame) -> None:
    img, mask, K, _ = frame
    pipe = PosePipeline(toy_record, "pgs+retrieval+none", query_segmenter="dataset")
    res = pipe.estimate(img, K, np.zeros_like(mask))
    assert res.T_cam_obj is None and "not found" in res.status
    res = pipe.estimate(img, K, None)  # no mask: whole image, retrieval cannot run
    assert res.T_cam_obj is None and "mask" in res.status and "whole image" in res.notes[0]


def test_learned_segmenter_missing_is_reported(toy_record) -> None:
    pipe = PosePipeline(toy_record, "pgs+retrieval+none", query_segmenter="learned")
    assert pipe.locator.unavailable and "corrnet.pt" in pipe.locator.unavailable


def test_overlay(tmp_path, toy_record, frame) -> None:
    img, mask, K, T = frame
    out = draw_pose(img, K, T, toy_record.meta.box3d)
    changed = np.any(out != img, axis=2)
    bb = mask_bbox(mask)
    ys, xs = np.nonzero(changed)
    assert changed.sum() > 100
    assert xs.min() > bb[0] - 40 and xs.max() < bb[2] + 40  # drawn around the object
    p = write_overlay(tmp_path / "o.png", img, K, None, toy_record.meta.box3d, "no pose")
    assert p.is_file()


def test_alternative_hypotheses_are_refined_and_the_lower_loss_kept(toy_record, frame) -> None:
    from pgpose.initializers.base import InitResult

    img, mask, K, T = frame
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST)
    crop = pipe.crop_for(K, mask_bbox(mask))
    ci, cm = cut(img, crop), cut(mask, crop)
    T_crop = T  # cropping keeps the camera's orientation and centre: the pose is the same
    bad = T_crop.copy()
    bad[:3, 3] += [0.03, 0.02, 0.05]
    for first, second in ((bad, T_crop), (T_crop, bad)):
        init = InitResult(first, "pnp", alternatives=[InitResult(second, "retrieval")])
        ref = pipe._refine_best(ci, crop.K, cm, init)
        assert [h["initializer"] for h in ref.info["hypotheses"]] == ["pnp", "retrieval"]
        assert ref.info["from"] == ("retrieval" if first is bad else "pnp")
        assert np.linalg.norm(ref.T_cam_obj[:3, 3] - T[:3, 3]) < 0.01
        summary = ref.summary()  # what `pgpose pose --json` and the eval journal report
        assert summary["from"] == ref.info["from"] and len(summary["hypotheses"]) == 2


@pytest.mark.parametrize("stage", ["coarse", "fine"])
def test_hypotheses_ranked_after_the_coarse_stages_finish_only_the_winner(toy_record, frame, stage) -> None:
    from pgpose.initializers.base import InitResult

    img, mask, K, T = frame
    two = ["refiner.sizes=[48,64]", "refiner.iterations=[3,3]", f"pipeline.hypothesis_stage={stage}"]
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=two)
    parts = []
    refine = pipe.refiner.refine

    def recording(*args, **kwargs):
        parts.append(kwargs.get("part", "all"))
        return refine(*args, **kwargs)

    pipe.refiner.refine = recording
    crop = pipe.crop_for(K, mask_bbox(mask))
    bad = T.copy()
    bad[:3, 3] += [0.03, 0.02, 0.05]
    init = InitResult(bad, "pnp", alternatives=[InitResult(T, "retrieval")])
    ref = pipe._refine_best(cut(img, crop), crop.K, cut(mask, crop), init)
    assert ref.info["from"] == "retrieval" and len(ref.info["hypotheses"]) == 2
    if stage == "coarse":
        assert parts == ["coarse", "coarse", "fine"]
        assert [s["size"] for s in ref.info["stages"]] == [64]
    else:
        assert parts == ["all", "all"] and [s["size"] for s in ref.info["stages"]] == [48, 64]
    assert PosePipeline(toy_record, "full", query_segmenter="dataset").settings.hypothesis_stage == "coarse"
    with pytest.raises(ConfigError, match="hypothesis_stage"):
        PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=["pipeline.hypothesis_stage=middle"])


def _same_loss_pipeline(toy_record, frame):
    """A full pipeline whose refiner keeps each pose and reports the same loss, and the frame's crop."""
    from pgpose.refiners.base import RefineResult

    class SameLoss:
        def refine(self, image, K, mask, T_init):
            return RefineResult(np.asarray(T_init).copy(), "same", loss=1.0)

    img, mask, K, _ = frame
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST)
    pipe.refiner, pipe._refiner_takes_matches = SameLoss(), False
    pipe.settings.hypothesis_relit_weight = 0.0  # the rules below without the relit weighing
    crop = pipe.crop_for(K, mask_bbox(mask))
    return pipe, crop, cut(img, crop), cut(mask, crop)


def test_hypotheses_with_the_same_loss_are_ranked_by_edges(toy_record, frame) -> None:
    from pgpose.initializers.base import InitResult

    T = frame[3]
    pipe, crop, ci, cm = _same_loss_pipeline(toy_record, frame)
    c = toy_record.gaussians.means.detach().double().mean(0).numpy()
    S = np.eye(4)
    S[:3, :3] = [[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]
    S[:3, 3] = c - S[:3, :3] @ c
    init = InitResult(T @ S, "pnp", alternatives=[InitResult(T, "pnp+flip0")])
    ref = pipe._refine_best(ci, crop.K, cm, init)
    assert ref.info["from"] == "pnp+flip0"
    edges = [h["edges"] for h in ref.info["hypotheses"]]
    assert edges[1] > edges[0]
    pipe.hypothesis_tolerance = -1.0  # nothing within tolerance: the lowest loss (the first) wins
    assert pipe._refine_best(ci, crop.K, cm, init).info["from"] == "pnp"


def test_the_relit_score_ranks_hypotheses_of_the_same_loss(toy_record, frame) -> None:
    """A pose whose render the crop's shading contradicts (the box turned a quarter about its
    axis, same silhouette scale) weighs its loss by 1 + relit and loses to the right one, with
    neither correspondences nor edges to tell them apart."""
    from pgpose.initializers.base import InitResult

    T = frame[3]
    pipe, crop, ci, cm = _same_loss_pipeline(toy_record, frame)
    pipe.hypothesis_tolerance = -1.0  # no edge tie-break
    c = toy_record.gaussians.means.detach().double().mean(0).numpy()
    S = np.eye(4)
    S[:3, :3] = [[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]
    S[:3, 3] = c - S[:3, :3] @ c
    init = InitResult(T @ S, "pnp", alternatives=[InitResult(T, "pnp+flip0")])
    assert pipe._refine_best(ci, crop.K, cm, init).info["from"] == "pnp"  # weight 0: a tie, the first
    pipe.settings.hypothesis_relit_weight = 1.0
    ref = pipe._refine_best(ci, crop.K, cm, init)
    relit = [h["relit"] for h in ref.info["hypotheses"]]
    assert ref.info["from"] == "pnp+flip0" and relit[1] < relit[0]


def test_refined_hypotheses_report_their_pose_and_correspondence_agreement(toy_record, frame) -> None:
    from pgpose.initializers.base import InitResult

    T = frame[3]
    pipe, crop, ci, cm = _same_loss_pipeline(toy_record, frame)
    pipe.hypothesis_tolerance = -1.0  # no edge tie-break needed here
    pts3d = toy_record.gaussians.means.detach().double().numpy()[::7]
    uvw = (pts3d @ T[:3, :3].T + T[:3, 3]) @ crop.K.T
    corr = (uvw[:, :2] / uvw[:, 2:], pts3d, np.ones(len(pts3d)))
    bad = T.copy()
    bad[:3, 3] += [0.03, 0.0, 0.0]
    init = InitResult(bad, "pnp", alternatives=[InitResult(T, "retrieval")], correspondences=corr)
    ref = pipe._refine_best(ci, crop.K, cm, init)
    hyps = ref.info["hypotheses"]
    assert hyps[1]["agreement"] == 1.0 and hyps[0]["agreement"] < 0.5
    np.testing.assert_allclose(hyps[1]["T_cam_obj"], T, atol=1e-6)
    assert ref.info["from"] == "retrieval"  # same loss: the pose the correspondences agree with wins
    pipe.hypothesis_agreement = 0.0  # the loss alone (a tie: the first)
    assert pipe._refine_best(ci, crop.K, cm, init).info["from"] == "pnp"
    with pytest.raises(ConfigError, match="hypothesis_agreement"):
        PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST, hypothesis_agreement=2.0)


def test_mask_round_resegments_with_the_refined_silhouette(toy_record, frame) -> None:
    img, mask, K, T = frame
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST, mask_rounds=1)
    crop = pipe.crop_for(K, mask_bbox(mask))
    ci, cm = cut(img, crop), cut(mask, crop)
    bled = cm.copy()
    ys, xs = np.nonzero(cm)
    bled[ys.max() - 3:ys.max() + 15, max(xs.min() - 20, 0):xs.max()] = True  # the mask runs into the background
    init = pipe.initializer.initialize(ci, crop.K, bled)
    first = pipe._refine_best(ci, crop.K, bled, init)
    ref, new_mask = pipe._mask_rounds(ci, crop.K, bled, init, first)
    assert new_mask.shape == bled.shape and (new_mask != bled).any()
    rounds = ref.summary()["mask_rounds"]
    assert len(rounds) == 1 and rounds[0]["changed"] and rounds[0]["iou_with_previous"] < 0.95
    assert ref.iterations > first.iterations and ref.seconds > first.seconds  # both refinements counted
    # a mask given by the caller is trusted: no rounds
    assert "mask_rounds" not in pipe.estimate(img, K, mask).to_dict()["refiner"]
    with pytest.raises(ConfigError, match="mask_rounds"):
        PosePipeline(toy_record, "full", mask_rounds=-1)


@pytest.mark.parametrize("mode", ["grabcut", "clip"])
def test_init_mask_round_cuts_what_the_initial_pose_does_not_cover(toy_record, frame, mode) -> None:
    img, mask, K, T = frame
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset",
                        overrides=[*FAST, "pipeline.init_mask_agreement=0.7", f"pipeline.init_mask_mode={mode}"])
    crop = pipe.crop_for(K, mask_bbox(mask))
    ci, cm = cut(img, crop), cut(mask, crop)
    bled = cm.copy()
    ys, xs = np.nonzero(cm)
    bled[ys.max() - 3:ys.max() + 15, max(xs.min() - 20, 0):xs.max()] = True  # the mask runs into the background

    def iou(a, b) -> float:
        return float((a & b).sum() / (a | b).sum())

    sure = InitResult(T, "pnp", info={"hypotheses": [{"pose": "pnp", "agreement": 0.9}]})
    notes: list[str] = []
    new = pipe._init_mask(ci, crop.K, bled, sure, notes)
    assert iou(new, cm) > iou(bled, cm) + 0.05 and iou(new, cm) > 0.9
    assert len(notes) == 1 and "agreement 0.90" in notes[0]
    # an initial pose that explains too few correspondences, or none, leaves the mask alone
    for hyps in ([{"pose": "pnp", "agreement": 0.5}], [{"pose": "retrieval", "agreement": None}], []):
        unsure = InitResult(T, "pnp", info={"hypotheses": hyps})
        assert (pipe._init_mask(ci, crop.K, bled, unsure, []) == bled).all()
    assert not PosePipeline(toy_record, "no-refiner", query_segmenter="dataset")._refines  # nothing to serve there
    for bad in ("pipeline.init_mask_agreement=1.5", "pipeline.init_mask_band=0", "pipeline.init_mask_mode=cut"):
        with pytest.raises(ConfigError, match="init_mask"):
            PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=[bad])


def _half_turn(record, axis: int) -> np.ndarray:
    """Object-frame transform: 180 degrees about an object axis through the Gaussians' centre."""
    c = record.gaussians.means.detach().double().mean(0).numpy()
    R = -np.eye(3)
    R[axis, axis] = 1.0
    S = np.eye(4)
    S[:3, :3], S[:3, 3] = R, c - R @ c
    return S


def test_flip_check_turns_a_pose_its_render_cannot_explain(toy_record, frame) -> None:
    img, mask, K, T = frame
    # the toy box's wrong turn scores 0.25-0.31 (relit misfit) after the short FAST refinement
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST, flip_check=0.2)
    crop = pipe.crop_for(K, mask_bbox(mask))
    ci, cm = cut(img, crop), cut(mask, crop)
    S = _half_turn(toy_record, 2)  # the box's shape is symmetric under it, its faces' colours are not
    pipe.initializer.flips = [_half_turn(toy_record, 0), S]
    wrong = pipe.refiner.refine(ci, crop.K, cm, T @ S)
    wrong.info = {"from": "pnp"}
    out, _ = pipe._check_flips(ci, crop.K, cm, wrong)
    info = out.summary()["flip_check"]
    assert info["relit"] > pipe.flip_check and info["tried"]["flip"] == 1 and info["tried"]["kept"]
    assert out.info["from"] == "pnp+flip1" and _rot_err(out.T_cam_obj[:3, :3], T[:3, :3]) < 5.0
    # a pose the render explains is left alone, without scoring the turns
    right = pipe.refiner.refine(ci, crop.K, cm, T)
    kept, _ = pipe._check_flips(ci, crop.K, cm, right)
    assert kept is right and "flip_check" not in kept.info
    # off by default: the wrong turn is left as it is, and no relit score is computed
    default = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST)
    assert default._check_flips(ci, crop.K, cm, wrong) == (wrong, None)
    with pytest.raises(ConfigError, match="flip_check"):
        PosePipeline(toy_record, "full", flip_margin=-0.1)


def test_pipeline_settings_come_from_the_variant(toy_record) -> None:
    from pgpose.variants import ResolvedVariant, resolve

    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset",
                        overrides=["pipeline.mask_rounds=0", "pipeline.query.prior_weight=0", "pipeline.margin=0.2"])
    assert pipe.mask_rounds == 0 and pipe.margin == 0.2 and pipe.settings.query.prior_weight == 0.0
    assert pipe.variant.configs["pipeline"]["query"]["prior_weight"] == 0.0  # travels with variant.json
    # an explicit argument wins over the variant's value
    assert PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=["pipeline.mask_rounds=0"],
                        mask_rounds=1).mask_rounds == 1
    with pytest.raises(ConfigError, match="mask_rounds"):
        PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=["pipeline.mask_rounds=-1"])
    with pytest.raises(ConfigError, match="prior_weight"):
        PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=["pipeline.query.prior_weight=2"])
    with pytest.raises(ConfigError, match="unknown field"):
        resolve("full", ["pipeline.mask_round=1"])
    # a variant.json written before the pipeline slot existed runs with the default settings
    old = resolve("full").to_dict()
    del old["components"]["pipeline"], old["configs"]["pipeline"]
    legacy = PosePipeline(toy_record, ResolvedVariant.from_dict(old), query_segmenter="dataset")
    assert legacy.settings == PipelineConfig()


def test_detail_crop_is_the_working_window_sharper(toy_record, frame) -> None:
    from types import SimpleNamespace

    import cv2

    img, mask, K, _ = frame
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset")
    assert pipe._detail(img, K, pipe.crop_for(K, mask_bbox(mask))) is None  # no learned segmenter
    pipe.locator.segmenter = SimpleNamespace(cfg=SimpleNamespace(detail_scale=2))
    wide = make_crop(K, 100, 50, 300, pipe.working_size)  # 300 image pixels: twice the working size fits
    detail = pipe._detail(img, K, wide)
    assert detail.shape == (2 * pipe.working_size, 2 * pipe.working_size, 3)
    down = cv2.resize(detail, (pipe.working_size,) * 2, interpolation=cv2.INTER_AREA)
    assert np.abs(down.astype(float) - cut(img, wide).astype(float)).mean() < 3.0  # the same window
    mid = make_crop(K, 100, 50, 200, pipe.working_size)  # at most the image's own resolution
    assert pipe._detail(img, K, mid).shape == (200, 200, 3)
    assert pipe._detail(img, K, make_crop(K, 100, 50, 100, pipe.working_size)) is None  # nothing to add
    pipe.locator.segmenter.cfg.detail_scale = 1
    assert pipe._detail(img, K, wide) is None


def test_spin_check_finds_the_turn_the_outline_fits(toy_record, frame) -> None:
    """A pose turned 60 degrees about the toy box's z axis (given to the pipeline as a spin
    axis) comes back: the IoU's best far local maximum is refined and kept; the right pose stays."""
    from pgpose.initializers.spin import SpinAxis

    img, mask, K, T = frame
    pipe = PosePipeline(toy_record, "full", query_segmenter="dataset", overrides=FAST)
    assert pipe.spin is None  # a box has no spin axis
    c = toy_record.gaussians.means.detach().double().mean(0).numpy()
    pipe.spin = SpinAxis(np.array([0.0, 0.0, 1.0]), c, 0.03)
    crop = pipe.crop_for(K, mask_bbox(mask))
    ci, cm = cut(img, crop), cut(mask, crop)
    wrong = pipe.refiner.refine(ci, crop.K, cm, T @ pipe.spin.turn(-60.0))
    wrong.info = {"from": "pnp"}
    out = pipe._check_spin(ci, crop.K, cm, wrong)
    info = out.summary()["spin"]
    assert info["tried"]["kept"] and info["tried"]["iou"] >= info["iou"] + pipe.settings.spin_gain
    assert out.info["from"].startswith("pnp+spin")
    assert 0.0 <= info["spread_deg"] <= 180.0  # measured from the kept turn
    # the box is symmetric in shape under a half turn about that axis: either is the outline's
    err = min(_rot_err(out.T_cam_obj[:3, :3], T[:3, :3]), _rot_err(out.T_cam_obj[:3, :3], T[:3, :3] @ _half_turn(toy_record, 2)[:3, :3]))
    assert err < 8.0
    right = pipe.refiner.refine(ci, crop.K, cm, T)
    kept = pipe._check_spin(ci, crop.K, cm, right)
    assert kept is right and not kept.info["spin"].get("tried", {}).get("kept", False)
    # the toy box's outline under a half turn about z is its own: the spread says so
    assert kept.info["spin"]["spread_deg"] == 180.0
    q = pipe._quality(ci, crop.K, cm, kept)
    assert q["spin_spread_deg"] == 180.0 and "silhouette_iou" in q
    with pytest.raises(ConfigError, match="spin_step_deg"):
        PosePipeline(toy_record, "full", overrides=["pipeline.spin_step_deg=180"])


def test_best_shift_finds_the_offset_within_reach() -> None:
    from pgpose.initializers.spin import best_shift

    sil = np.zeros((64, 64), bool)
    sil[20:40, 10:30] = True
    mask = np.roll(np.roll(sil, 3, axis=1), -5, axis=0)
    assert best_shift(sil, mask, 6) == (1.0, (3, -5))
    iou, (dx, dy) = best_shift(sil, mask, 2)  # out of reach: the closest it may go
    assert iou < 1.0 and abs(dx) <= 2 and abs(dy) <= 2
    assert best_shift(sil, sil, 0) == (1.0, (0, 0))
