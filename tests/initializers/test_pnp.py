"""PnP-RANSAC on synthetic correspondences and the ``pnp`` initialiser with its fallback."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers_init import query_view, rot_err_deg

from pgpose import registry
from pgpose.errors import ConfigError, ShapeError
from pgpose.geometry import so3_exp
from pgpose.initializers import PnPConfig, PnPInitializer, solve_pnp
from pgpose.initializers.solve import refine_rotation
from pgpose.templates import look_at


def _points_scene(rng, n: int):
    """A camera looking at ``n`` random object points: ``T, K, pts (n, 3), pc (n, 3) camera-frame, uv (n, 2)``."""
    T = look_at(np.array([0.2, -0.3, 0.25]), np.zeros(3), np.array([0.0, 0, 1]))
    K = np.array([[300.0, 0, 70.0], [0, 310.0, 60.0], [0, 0, 1]])
    pts = rng.uniform(-0.05, 0.05, (n, 3))
    pc = pts @ T[:3, :3].T + T[:3, 3]
    uv = pc @ K.T
    return T, K, pts, pc, uv[:, :2] / uv[:, 2:]


def test_solve_pnp_recovers_pose_with_noise_and_outliers(rng) -> None:
    T, K, pts, _, uv = _points_scene(rng, 200)
    uv = uv + rng.normal(0, 0.5, (200, 2))
    out = rng.random(200) < 0.4
    uv[out] = rng.uniform(0, 128, (out.sum(), 2))
    sol = solve_pnp(uv, pts, K, threshold_px=3.0, seed=1)
    assert sol.T_cam_obj is not None
    assert rot_err_deg(sol.T_cam_obj[:3, :3], T[:3, :3]) < 0.5
    assert np.linalg.norm(sol.T_cam_obj[:3, 3] - T[:3, 3]) < 2e-3
    assert sol.inliers[~out].mean() > 0.95 and sol.inliers[out].mean() < 0.1
    assert sol.reproj_error_px < 1.5
    again = solve_pnp(uv, pts, K, threshold_px=3.0, seed=1)
    np.testing.assert_array_equal(again.T_cam_obj, sol.T_cam_obj)  # seeded


def test_refine_rotation_turns_about_the_fixed_centre(rng) -> None:
    T, K, pts, pc, uv = _points_scene(rng, 300)
    uv = uv + rng.normal(0, 0.3, (300, 2))
    out = rng.random(300) < 0.3
    uv[out] += rng.uniform(-40, 40, (out.sum(), 2))  # gross outliers: the Huber weights must hold
    center = np.array([0.01, -0.02, 0.005])
    start = T.copy()
    start[:3, :3] = so3_exp(torch.tensor([0.12, -0.08, 0.1], dtype=torch.float64)).numpy() @ T[:3, :3]
    start[:3, 3] = T[:3, :3] @ center + T[:3, 3] - start[:3, :3] @ center  # same centre, turned about it
    assert rot_err_deg(start[:3, :3], T[:3, :3]) > 8
    clean = refine_rotation(start, K, uv[~out], pts[~out], center)
    assert rot_err_deg(clean[:3, :3], T[:3, :3]) < 0.1
    Ks = K.copy()
    Ks[0, 1] = 25.0  # a skewed camera: the Jacobian must follow it
    uvs = pc[~out] @ Ks.T
    skewed = refine_rotation(start, Ks, uvs[:, :2] / uvs[:, 2:], pts[~out], center)
    assert rot_err_deg(skewed[:3, :3], T[:3, :3]) < 0.01
    got = refine_rotation(start, K, uv, pts, center)
    assert rot_err_deg(got[:3, :3], T[:3, :3]) < 1.0  # Huber is not redescending: a little bias remains
    np.testing.assert_allclose(got[:3, :3] @ center + got[:3, 3], start[:3, :3] @ center + start[:3, 3], atol=1e-12)
    np.testing.assert_allclose(got[:3, :3] @ got[:3, :3].T, np.eye(3), atol=1e-9)


def test_refine_rotation_keeps_the_pose_without_points() -> None:
    T = look_at(np.array([0.0, -0.3, 0.2]), np.zeros(3), np.array([0.0, 0, 1]))
    np.testing.assert_allclose(refine_rotation(T, np.eye(3), np.zeros((0, 2)), np.zeros((0, 3)), np.zeros(3)), T)
    with pytest.raises(ShapeError, match="2D points"):
        refine_rotation(T, np.eye(3), np.zeros((4, 2)), np.zeros((3, 3)), np.zeros(3))


def test_solve_pnp_too_few_points() -> None:
    sol = solve_pnp(np.zeros((3, 2)), np.zeros((3, 3)), np.eye(3))
    assert sol.T_cam_obj is None and not sol.inliers.any()


def test_pnp_with_sift_recovers_a_template_view(toy_record) -> None:
    img, mask, K, T = query_view(toy_record, 6, 0.0, size=64, offset=(0, 0, 0))
    init = PnPInitializer(PnPConfig(features="sift", min_inliers=6))
    init.attach(toy_record)
    res = init.initialize(img, K, mask)
    assert res.name == "pnp" and res.fallback is None and res.inliers >= 6
    p2, p3 = res.matches
    assert p2.shape == (res.inliers, 2) and p3.shape == (res.inliers, 3)
    assert rot_err_deg(res.T_cam_obj[:3, :3], T[:3, :3]) < 5.0
    assert np.linalg.norm(res.T_cam_obj[:3, 3] - T[:3, 3]) < 0.01


def test_missing_source_falls_back_to_retrieval_with_reason(toy_record) -> None:
    init = registry.build("initializer", "pnp")  # default features: learned (no network in the toy record)
    init.attach(toy_record)
    img, mask, K, _ = query_view(toy_record, 3, 0.0)
    res = init.initialize(img, K, mask)
    assert res.name == "retrieval" and res.T_cam_obj is not None
    assert "'learned' unavailable" in res.fallback


def test_too_few_inliers_falls_back_with_reason(toy_record) -> None:
    init = PnPInitializer(PnPConfig(features="sift", min_inliers=10_000))
    init.attach(toy_record)
    img, mask, K, _ = query_view(toy_record, 3, 0.0)
    res = init.initialize(img, K, mask)
    assert res.name == "retrieval" and "min_inliers=10000" in res.fallback
    no_fb = PnPInitializer(PnPConfig(features="sift", min_inliers=10_000, fallback=False))
    no_fb.attach(toy_record)
    res = no_fb.initialize(img, K, mask)
    assert res.T_cam_obj is None and res.status.startswith("pnp failed")


def test_retrieval_fallback_without_mask_reports_status(toy_record) -> None:
    init = registry.build("initializer", "pnp", features="sift", min_inliers=10_000)
    init.attach(toy_record)
    img, _, K, _ = query_view(toy_record, 3, 0.0)
    res = init.initialize(img, K, None)
    assert res.T_cam_obj is None and "mask" in res.status


@pytest.mark.parametrize("solver", ["sqpnp", "epnp"])
def test_solvers(solver, rng) -> None:
    T = look_at(np.array([0.0, -0.3, 0.2]), np.zeros(3), np.array([0.0, 0, 1]))
    K = np.array([[200.0, 0, 64], [0, 200, 64], [0, 0, 1]])
    pts = rng.uniform(-0.05, 0.05, (30, 3))
    uv = (pts @ T[:3, :3].T + T[:3, 3]) @ K.T
    sol = solve_pnp(uv[:, :2] / uv[:, 2:], pts, K, solver=solver)
    assert rot_err_deg(sol.T_cam_obj[:3, :3], T[:3, :3]) < 0.1


def _wrong_source(record, K, T_wrong, n=80):
    """A correspondence source whose matches are consistent with the wrong pose ``T_wrong``."""
    from pgpose.correspondences.base import Correspondences

    X = record.gaussians.means.detach().double().numpy()[:: max(1, len(record.gaussians.means) // n)][:n]
    Xc = X @ T_wrong[:3, :3].T + T_wrong[:3, 3]
    uv = Xc[:, :2] / Xc[:, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]

    class Source:
        def correspond(self, image, K_, mask=None):
            return Correspondences(uv, X, np.ones(len(X)), {})

    return Source()


def test_select_keeps_the_hypothesis_whose_silhouette_fits(toy_record) -> None:
    img, mask, K, T = query_view(toy_record, 5, 0.0)
    T_wrong = T.copy()
    T_wrong[:3, :3] = look_at(np.array([0.0, 0.0, 0.3]), np.zeros(3), np.array([0.0, 1.0, 0.0]))[:3, :3]
    T_wrong[0, 3] += 0.03  # another viewpoint, off to the side: confident but wrong PnP
    for select, expect in ((False, "pnp"), (True, "retrieval")):
        init = PnPInitializer(PnPConfig(features="sift", min_inliers=6, select=select, fit_translation=False, contour_rounds=0, rank=False))
        init.attach(toy_record)
        init.source = _wrong_source(toy_record, K, T_wrong)
        res = init.initialize(img, K, mask)
        assert res.name == expect and res.T_cam_obj is not None
        if select:
            sel = res.info["selected"]
            assert sel["pose"] == "retrieval" and sel["retrieval_iou"] > sel["pnp_iou"] and res.matches is None
            assert [a.name for a in res.alternatives] == ["pnp"]  # hypotheses=2: the other one goes along
        else:
            np.testing.assert_allclose(res.T_cam_obj[:3, 3], T_wrong[:3, 3], atol=1e-4)


def test_ranking_follows_the_correspondences(toy_record) -> None:
    """With ``rank`` the hypothesis that explains the correspondences comes first, whatever the
    silhouette prefers; every hypothesis's agreement is reported, best first."""
    img, mask, K, T = query_view(toy_record, 5, 0.0)
    T_wrong = T.copy()
    T_wrong[:3, :3] = look_at(np.array([0.0, 0.0, 0.3]), np.zeros(3), np.array([0.0, 1.0, 0.0]))[:3, :3]
    T_wrong[0, 3] += 0.03
    init = PnPInitializer(PnPConfig(features="sift", min_inliers=6, fit_translation=False, contour_rounds=0, flip_hypotheses=False))
    init.attach(toy_record)
    init.source = _wrong_source(toy_record, K, T_wrong)
    res = init.initialize(img, K, mask)
    assert res.info["selected"]["pose"] == "retrieval"  # the silhouette prefers retrieval ...
    assert res.name == "pnp" and [a.name for a in res.alternatives] == ["retrieval"]  # ... the correspondences PnP
    ranking = res.info["hypotheses"]
    assert [r["pose"] for r in ranking] == ["pnp", "retrieval"]
    assert ranking[0]["agreement"] > 0.95 > ranking[1]["agreement"]
    assert res.summary()["hypotheses"] == ranking
    p2, p3, w = res.correspondences  # handed on, so the pipeline can score the refined poses alike
    assert p2.shape == (len(p3), 2) and p3.shape[1] == 3 and w.shape == (len(p3),)
    one = PnPInitializer(PnPConfig(features="sift", min_inliers=6, fit_translation=False, contour_rounds=0, hypotheses=1))
    one.attach(toy_record)
    one.source = init.source
    assert one.initialize(img, K, mask).alternatives == []


def test_silhouette_scorer(toy_record) -> None:
    from pgpose.errors import PgposeError
    from pgpose.initializers.verify import SilhouetteScorer

    img, mask, K, T = query_view(toy_record, 2, 10.0)
    scorer = SilhouetteScorer(64)
    with pytest.raises(PgposeError, match="attach"):
        scorer.iou(T, K, mask)
    scorer.attach(toy_record.gaussians)
    shifted = T.copy()
    shifted[0, 3] += 0.02
    behind = T.copy()
    behind[2, 3] = -1.0
    assert scorer.iou(T, K, mask) > 0.85 > scorer.iou(shifted, K, mask)
    assert scorer.iou(behind, K, mask) == 0.0
    sil = scorer.silhouette(T, K, mask.shape)  # at the crop's resolution
    assert sil.shape == mask.shape and (sil & mask).sum() / (sil | mask).sum() > 0.85
    assert scorer.silhouette(behind, K, mask.shape) is None


def _moved(T, depth_scale, dx):
    """``T`` with the object pushed along its viewing ray by ``depth_scale`` and shifted by ``dx`` metres."""
    out = T.copy()
    out[:3, 3] = T[:3, 3] * depth_scale + np.array([dx, 0.0, 0.0])
    return out


@pytest.mark.parametrize("depth_scale, dx", [(0.85, 0.01), (1.15, -0.008)])
def test_fit_translation_recovers_depth_and_offset(toy_record, depth_scale, dx) -> None:
    from pgpose.initializers.verify import SilhouetteScorer

    img, mask, K, T = query_view(toy_record, 4, 20.0)
    scorer = SilhouetteScorer(128)
    scorer.attach(toy_record.gaussians)
    centre = np.asarray(toy_record.meta.box3d).mean(0)
    start = _moved(T, depth_scale, dx)
    fitted, before, after = scorer.fit_translation(start, K, mask, centre)
    np.testing.assert_array_equal(fitted[:3, :3], start[:3, :3])  # the rotation is kept
    err0 = np.linalg.norm(start[:3, 3] - T[:3, 3])
    assert np.linalg.norm(fitted[:3, 3] - T[:3, 3]) < 0.2 * err0
    assert after > before and after > 0.85


def test_fit_translation_keeps_the_pose_when_nothing_improves(toy_record) -> None:
    from pgpose.initializers.verify import SilhouetteScorer

    img, mask, K, T = query_view(toy_record, 4, 20.0)
    scorer = SilhouetteScorer(64)
    scorer.attach(toy_record.gaussians)
    behind = T.copy()
    behind[2, 3] = -1.0
    fitted, before, after = scorer.fit_translation(behind, K, mask, np.zeros(3))
    np.testing.assert_array_equal(fitted, behind)
    assert before == after == 0.0


def _turned(record, T, deg: float, axis: int = 2) -> np.ndarray:
    """``T`` turned by ``deg`` about an object axis through the Gaussians' centre."""
    c = record.gaussians.means.detach().double().mean(0).numpy()
    v = np.zeros(3)
    v[axis] = np.radians(deg)
    R = so3_exp(torch.tensor(v)).numpy()
    S = np.eye(4)
    S[:3, :3], S[:3, 3] = R, c - R @ c
    return T @ S


def test_fit_translation_depth_search_corrects_the_area_bias_of_a_turned_pose(toy_record) -> None:
    from pgpose.initializers.verify import SilhouetteScorer

    img, mask, K, T = query_view(toy_record, 4, 20.0)
    scorer = SilhouetteScorer(128)
    scorer.attach(toy_record.gaussians)
    centre = np.asarray(toy_record.meta.box3d).mean(0)
    start = _moved(_turned(toy_record, T, 8.0, axis=0), 1.08, 0.0)
    plain, _, iou_plain = scorer.fit_translation(start, K, mask, centre)
    searched, _, iou_searched = scorer.fit_translation(start, K, mask, centre, depth_range=0.1, depth_steps=11)
    assert iou_searched >= iou_plain
    np.testing.assert_array_equal(searched[:3, :3], start[:3, :3])
    # the search moves along the ray through the centre only
    c0, c1 = (P[:3, :3] @ centre + P[:3, 3] for P in (plain, searched))
    assert np.linalg.norm(np.cross(c0, c1)) < 1e-9 * np.linalg.norm(c0) ** 2 + 1e-12
    with pytest.raises(ConfigError, match="fit_depth"):
        PnPConfig(fit_depth_range=1.5).check()
    with pytest.raises(ConfigError, match="fit_rotation_rounds"):
        PnPConfig(fit_rotation_rounds=-1).check()


def test_relit_score_explains_a_new_light_only_at_the_true_pose(toy_record) -> None:
    from pgpose.initializers.verify import SilhouetteScorer

    img, mask, K, T = query_view(toy_record, 2, 10.0, size=128)
    relit = np.clip(img.astype(np.float32) * np.array([0.7, 0.9, 1.2]) + 12, 0, 255).astype(np.uint8)
    scorer = SilhouetteScorer(128)
    scorer.attach(toy_record.gaussians)
    true = scorer.relit(T, K, relit, mask)
    assert 0.0 <= true < 0.15
    assert scorer.relit(_turned(toy_record, T, 90.0), K, relit, mask) > true + 0.1
    behind = T.copy()
    behind[2, 3] = -1.0
    assert scorer.relit(behind, K, relit, mask) == 1.0
    assert scorer.relit(T, K, relit, np.zeros_like(mask)) == 1.0


def test_pnp_fits_the_translation_of_a_too_close_solution(toy_record) -> None:
    img, mask, K, T = query_view(toy_record, 5, 0.0)
    close = _moved(T, 0.85, 0.0)  # what regressed coordinates shrunk towards the centre give
    for fit in (False, True):
        init = PnPInitializer(PnPConfig(features="sift", min_inliers=6, select=False, fit_translation=fit,
                                        fit_rotation_rounds=1, contour_rounds=0))
        init.attach(toy_record)
        init.source = _wrong_source(toy_record, K, close)
        res = init.initialize(img, K, mask)
        err = np.linalg.norm(res.T_cam_obj[:3, 3] - T[:3, 3])
        if fit:
            fit_info = res.info["translation_fit"]
            assert fit_info["iou_after"] > fit_info["iou_before"] and fit_info["rotation_rounds"] == 1
            assert err < 0.2 * np.linalg.norm(close[:3, 3] - T[:3, 3])
        else:
            assert "translation_fit" not in res.info
            np.testing.assert_allclose(res.T_cam_obj[:3, 3], close[:3, 3], atol=1e-4)


def test_edge_agreement_prefers_the_true_pose(toy_record) -> None:
    from pgpose.initializers.verify import SilhouetteScorer

    img, mask, K, T = query_view(toy_record, 2, 10.0)
    scorer = SilhouetteScorer(128)
    scorer.attach(toy_record.gaussians)
    turned = T.copy()
    c = toy_record.gaussians.means.detach().double().mean(0).numpy()
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # 90 deg about the object's z through its centre
    S = np.eye(4)
    S[:3, :3], S[:3, 3] = R, c - R @ c
    turned = T @ S
    true, other = scorer.orientation(T, K, img, mask), scorer.orientation(turned, K, img, mask)
    assert 0.0 <= other < true <= 1.0
    empty = np.zeros_like(mask)
    assert scorer.orientation(T, K, img, empty) == 0.0


def test_flip_hypotheses_are_handed_on(toy_record) -> None:
    from pgpose.initializers.symmetry import near_symmetries

    img, mask, K, T = query_view(toy_record, 2, 10.0)
    init = PnPInitializer(PnPConfig(features="sift", min_inliers=6, flip_hypotheses=True, flip_max_chamfer=0.2,
                                    rank=False, hypotheses=10))
    init.attach(toy_record)
    expected = near_symmetries(toy_record.gaussians.means.double().numpy(), float(toy_record.meta.diameter), 0.2,
                               init.cfg.flip_max)
    assert len(init.flips) == len(expected) >= 1
    res = init.initialize(img, K, mask)
    flips = [a for a in res.alternatives if "+flip" in a.name]
    assert len(flips) == len(init.flips)
    for a, S in zip(flips, init.flips):
        np.testing.assert_allclose(a.T_cam_obj, res.T_cam_obj @ S)
    assert [h["agreement"] for h in res.info["hypotheses"]] == [None] * (len(res.alternatives) + 1)


def test_pnp_contour_fit_corrects_shrunk_correspondences(toy_record) -> None:
    img, mask, K, T = query_view(toy_record, 5, 0.0, size=128)
    c = toy_record.center
    X = toy_record.gaussians.means.detach().double().numpy()[::10][:80]
    P = X @ T[:3, :3].T + T[:3, 3]
    uv = (P @ K.T)[:, :2] / P[:, 2:]
    from pgpose.correspondences.base import Correspondences

    class Shrunk:  # 3D points pulled 10 % towards the centre, as regressed coordinates come
        def correspond(self, image, K_, mask=None):
            return Correspondences(uv, c + 0.9 * (X - c), np.ones(len(X)), {})

    errs = {}
    for rounds in (0, 3):
        # the query is the Gaussians' own render, whose mask is alpha > 0.5
        init = PnPInitializer(PnPConfig(features="sift", min_inliers=6, select=False, fit_translation=False,
                                        contour_rounds=rounds, contour_alpha=0.5, flip_hypotheses=False))
        init.attach(toy_record)
        init.source = Shrunk()
        res = init.initialize(img, K, mask)
        errs[rounds] = np.linalg.norm(res.T_cam_obj[:3, 3] - T[:3, 3])
        assert ("contour_fit" in res.info) == (rounds > 0)
        if rounds:
            assert res.info["contour_fit"]["kept"]
    assert errs[3] < 0.5 * errs[0]


def test_ranking_weighs_in_the_relit_score(toy_record) -> None:
    """Correspondences that all agree on a wrong view win on agreement alone; with the relit
    score weighed in, the pose whose render explains the crop's shading ranks first."""
    img, mask, K, T = query_view(toy_record, 5, 0.0)
    T_wrong = T.copy()
    T_wrong[:3, :3] = look_at(np.array([0.0, 0.0, 0.3]), np.zeros(3), np.array([0.0, 1.0, 0.0]))[:3, :3]
    T_wrong[0, 3] += 0.03
    cfg = dict(features="sift", min_inliers=6, fit_translation=False, contour_rounds=0, flip_hypotheses=False)
    ranks = {}
    for w in (0.0, 5.0):
        init = PnPInitializer(PnPConfig(**cfg, rank_relit_weight=w))
        init.attach(toy_record)
        init.source = _wrong_source(toy_record, K, T_wrong)
        res = init.initialize(img, K, mask)
        ranks[w] = [(r["pose"], r.get("relit")) for r in res.info["hypotheses"]]
    assert [p for p, _ in ranks[0.0]] == ["pnp", "retrieval"] and all(r is None for _, r in ranks[0.0])
    (first, r_first), (second, r_second) = ranks[5.0]
    assert first == "retrieval" and second == "pnp" and r_first < r_second
    with pytest.raises(ConfigError, match="rank_relit_weight"):
        PnPConfig(rank_relit_weight=-1.0).check()
