"""The ``gs`` refiner converges from perturbed poses; ``none`` returns its input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pgpose import registry
from pgpose.errors import ConfigError, ShapeError
from pgpose.geometry import so3_exp
from pgpose.pose.toy import render_view
from pgpose.refiners import GSRefiner, GSRefinerConfig
from pgpose.refiners.base import accepts_keyword, accepts_matches
from pgpose.refiners.losses import (
    affine_photometric_loss,
    blur,
    edge_distance_map,
    edge_loss,
    outside_weights,
    relit_photometric_loss,
    reprojection_loss,
    silhouette_loss,
)
from pgpose.templates import look_at

K = np.array([[190.0, 0, 62.0], [0, 190.0, 66.0], [0, 0, 1]])


def _errors(T: np.ndarray, T_gt: np.ndarray) -> tuple[float, float]:
    c = (np.trace(T[:3, :3].T @ T_gt[:3, :3]) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1)))), float(np.linalg.norm(T[:3, 3] - T_gt[:3, 3]))


def _perturb(T: np.ndarray, axis: np.ndarray, deg: float, shift: np.ndarray) -> np.ndarray:
    """Rotate about the object's origin (the box centre) and shift in the camera frame."""
    R = so3_exp(torch.tensor(axis / np.linalg.norm(axis) * np.radians(deg))).numpy()
    out = T.copy()
    out[:3, :3] = R @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + shift
    return out


@pytest.fixture(scope="module")
def scene(toy_record):
    T_gt = look_at(np.array([0.18, -0.22, 0.16]), np.zeros(3), np.array([0.0, 0, 1]))
    img, mask = render_view(toy_record.gaussians, K, T_gt, 128, 128)
    relit = np.clip(img.astype(np.float32) * np.array([0.6, 0.8, 1.25]) + 10, 0, 255).astype(np.uint8)
    return relit, mask, T_gt


CFG = dict(sizes=[64, 128], iterations=[30, 20])


@pytest.mark.parametrize(("axis", "deg", "shift"), [((1, 0.3, 0), 12.0, (0.01, -0.005, 0.0)),
                                                    ((0, 0.2, 1), 15.0, (-0.008, 0.0, 0.015))])
def test_gs_refiner_reduces_the_error_under_other_lighting(toy_record, scene, axis, deg, shift) -> None:
    img, mask, T_gt = scene
    T0 = _perturb(T_gt, np.array(axis, float), deg, np.array(shift))
    ref = registry.build("refiner", "gs", CFG)
    ref.attach(toy_record)
    res = ref.refine(img, K, mask, T0)
    r0, t0 = _errors(T0, T_gt)
    r1, t1 = _errors(res.T_cam_obj, T_gt)
    assert r1 < 0.4 * r0 and t1 < 0.4 * t0, (r0, t0, r1, t1)
    assert res.loss < res.initial_loss and 0 < res.iterations <= sum(CFG["iterations"])
    assert res.status == "ok" and set(res.info["terms"]) == {"silhouette", "edge", "photometric"}


def test_gs_refiner_is_deterministic_and_keeps_a_good_pose(toy_record, scene) -> None:
    img, mask, T_gt = scene
    ref = GSRefiner(GSRefinerConfig(sizes=[128], iterations=[8], patience=3))
    ref.attach(toy_record)
    a = ref.refine(img, K, mask, T_gt)
    b = ref.refine(img, K, mask, T_gt)
    np.testing.assert_array_equal(a.T_cam_obj, b.T_cam_obj)
    r, t = _errors(a.T_cam_obj, T_gt)
    assert r < 1.5 and t < 2e-3


def test_gs_refiner_without_mask_returns_input(toy_record, scene) -> None:
    img, _, T_gt = scene
    ref = registry.build("refiner", "gs", CFG)
    ref.attach(toy_record)
    res = ref.refine(img, K, None, T_gt)
    np.testing.assert_array_equal(res.T_cam_obj, T_gt)
    assert "no query mask" in res.status


def test_none_refiner_returns_input(scene) -> None:
    _, _, T_gt = scene
    res = registry.build("refiner", "none").refine(np.zeros((4, 4, 3), np.uint8), K, None, T_gt)
    np.testing.assert_array_equal(res.T_cam_obj, T_gt)
    assert res.iterations == 0


def test_losses() -> None:
    m = torch.zeros(16, 16)
    m[4:12, 4:12] = 1
    assert float(silhouette_loss(m, m)) == 0.0 and float(silhouette_loss(torch.zeros_like(m), m)) > 0.9
    dist = torch.from_numpy(edge_distance_map(m.numpy()))
    shifted = torch.roll(m, 3, dims=1)
    assert float(edge_loss(m, dist)) < float(edge_loss(shifted, dist))
    rgb = torch.rand(16, 16, 3)
    target = rgb * torch.tensor([0.5, 1.5, 0.8]) + 0.1  # gain and bias per channel
    assert float(affine_photometric_loss(rgb, target, m)) < 1e-2
    assert float(affine_photometric_loss(torch.rand(16, 16, 3), target, m)) > 0.5
    # gradients are finite differences' match (float64)
    a = torch.rand(8, 8, dtype=torch.float64, requires_grad=True)
    mm = torch.rand(8, 8, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda x: silhouette_loss(x, mm), (a,))
    assert torch.autograd.gradcheck(lambda x: blur(x[..., None], 1.0), (a,))
    assert float(blur(torch.ones(9, 9, 1))[4, 4, 0]) == pytest.approx(1.0)
    assert torch.autograd.gradcheck(lambda x: edge_loss(x, mm), (a,))


def test_relit_photometric_loss_explains_a_new_directional_light() -> None:
    gen = torch.Generator().manual_seed(0)
    n = torch.nn.functional.normalize(torch.randn(20, 20, 3, generator=gen), dim=-1)
    rgb = 0.2 + 0.6 * torch.rand(20, 20, 3, generator=gen)
    w = torch.ones(20, 20)
    relight = 0.7 + n @ torch.tensor([0.3, -0.2, 0.25])  # a shading ratio linear in the normal
    target = rgb * relight[..., None] * torch.tensor([0.9, 1.1, 1.0]) + 0.05
    assert float(relit_photometric_loss(rgb, target, n, w)) < 1e-3
    assert float(affine_photometric_loss(rgb, target, w)) > 10 * float(relit_photometric_loss(rgb, target, n, w))
    other = 0.2 + 0.6 * torch.rand(20, 20, 3, generator=gen)
    assert float(relit_photometric_loss(other, target, n, w)) > 0.5
    # zero weight outside a region: only the region counts
    w2 = torch.zeros(20, 20)
    w2[:10] = 1
    mixed = torch.cat((target[:10], torch.rand(10, 20, 3, generator=gen)))
    assert float(relit_photometric_loss(rgb, mixed, n, w2)) < 1e-3
    # gradients match finite differences (float64)
    r = rgb[:6, :6].double().requires_grad_(True)
    nn_ = n[:6, :6].double().requires_grad_(True)
    t, ww = target[:6, :6].double() + 0.01 * torch.rand(6, 6, 3, generator=gen).double(), w[:6, :6].double()
    assert torch.autograd.gradcheck(lambda a, b: relit_photometric_loss(a, t, b, ww), (r, nn_))


def test_relit_refiner_reduces_the_error(toy_record, scene) -> None:
    img, mask, T_gt = scene
    T0 = _perturb(T_gt, np.array([1, 0.3, 0.0]), 12.0, np.array([0.01, -0.005, 0.0]))
    ref = registry.build("refiner", "gs", {**CFG, "photometric": "relit", "photometric_weight": 0.3})
    ref.attach(toy_record)
    res = ref.refine(img, K, mask, T0)
    r0, t0 = _errors(T0, T_gt)
    r1, t1 = _errors(res.T_cam_obj, T_gt)
    assert r1 < 0.5 * r0 and t1 < t0
    with pytest.raises(ConfigError, match="photometric"):
        registry.build("refiner", "gs", {"photometric": "phong"})


def _matches(record, T: np.ndarray, n: int = 60, noise_px: float = 0.5, seed: int = 0):
    """Projections of ``n`` Gaussian centres under ``T`` (with pixel noise): PnP-like inliers."""
    rng = np.random.default_rng(seed)
    X = record.gaussians.means.detach().double().numpy()
    X = X[rng.choice(len(X), n, replace=False)]
    Xc = X @ T[:3, :3].T + T[:3, 3]
    uv = (Xc[:, :2] / Xc[:, 2:]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return uv + rng.normal(scale=noise_px, size=uv.shape), X


def test_keypoint_term_holds_the_pose_against_a_wrong_mask(toy_record, scene) -> None:
    """A query mask displaced from the object drags the silhouette-only refinement after it;
    the initialiser's inliers (the keypoint term) keep the pose near the truth."""
    img, mask, T_gt = scene
    wrong = np.roll(mask, 8, axis=1)  # the segmenter put the object 8 px to the right
    T0 = _perturb(T_gt, np.array([1.0, 0.3, 0.0]), 4.0, np.array([0.002, 0.0, 0.0]))
    ref = registry.build("refiner", "gs", dict(CFG, keypoint_weight=40.0))
    ref.attach(toy_record)
    plain = ref.refine(img, K, wrong, T0)
    with_kp = ref.refine(img, K, wrong, T0, matches=_matches(toy_record, T_gt))
    assert "keypoint" in with_kp.info["terms"] and "keypoint" not in plain.info["terms"]
    t_plain = np.linalg.norm(plain.T_cam_obj[:3, 3] - T_gt[:3, 3])
    t_kp = np.linalg.norm(with_kp.T_cam_obj[:3, 3] - T_gt[:3, 3])
    assert t_kp < 0.5 * t_plain, (t_kp, t_plain)


def test_keypoint_term_checks() -> None:
    with pytest.raises(ConfigError, match="keypoint_weight"):
        GSRefiner(GSRefinerConfig(keypoint_weight=-1.0))
    ref = GSRefiner(GSRefinerConfig(keypoint_weight=1.0))
    with pytest.raises(ShapeError, match="matches"):
        ref._keypoints((np.zeros((5, 3)), np.zeros((5, 3))), K, 128.0)
    assert ref._keypoints((np.zeros((3, 2)), np.zeros((3, 3))), K, 128.0) is None  # too few to count


def test_reprojection_loss_zero_at_the_pose_and_gradients() -> None:
    rng = np.random.default_rng(1)
    X = torch.tensor(rng.normal(scale=0.05, size=(20, 3)))
    T = torch.eye(4, dtype=torch.float64)
    T[:3, 3] = torch.tensor([0.01, -0.02, 0.5])
    Kt = torch.tensor(K)
    Xc = X @ T[:3, :3].T + T[:3, 3]
    uv = torch.stack([Kt[0, 0] * Xc[:, 0] / Xc[:, 2] + Kt[0, 2], Kt[1, 1] * Xc[:, 1] / Xc[:, 2] + Kt[1, 2]], 1)
    assert float(reprojection_loss(T, Kt, uv, X, 128.0, 0.01)) == pytest.approx(0.0, abs=1e-12)
    far = uv + 50.0
    assert float(reprojection_loss(T, Kt, far, X, 128.0, 0.01)) == pytest.approx(50 * np.sqrt(2) / 128, rel=0.05)

    def f(t: torch.Tensor) -> torch.Tensor:
        Tt = torch.eye(4, dtype=torch.float64).index_put((torch.arange(3), torch.full((3,), 3)), t)
        return reprojection_loss(Tt, Kt, uv + 1.0, X, 128.0, 0.01)

    assert torch.autograd.gradcheck(f, (T[:3, 3].clone().requires_grad_(True),))


def test_accepts_matches() -> None:
    class Old:
        def refine(self, image, K, mask, T_init):
            return T_init

    class Kw:
        def refine(self, image, K, mask, T_init, **kw):
            return T_init

    assert not accepts_matches(Old()) and accepts_matches(Kw())
    assert accepts_matches(GSRefiner()) and accepts_matches(registry.build("refiner", "none"))


def test_refining_again_runs_only_the_again_stages(toy_record, scene) -> None:
    img, mask, T_gt = scene
    ref = GSRefiner(GSRefinerConfig(sizes=[64, 96], iterations=[10, 10], again_sizes=[96], again_iterations=[4]))
    ref.attach(toy_record)
    res = ref.refine(img, K, mask, T_gt, again=True)
    assert [s["size"] for s in res.info["stages"]] == [96] and res.iterations <= 4
    assert [s["size"] for s in ref.refine(img, K, mask, T_gt).info["stages"]] == [64, 96]
    with pytest.raises(ConfigError, match="again_sizes"):
        GSRefiner(GSRefinerConfig(again_sizes=[96, 128], again_iterations=[5]))
    with pytest.raises(ConfigError, match=">= 8 px"):
        GSRefiner(GSRefinerConfig(again_sizes=[4], again_iterations=[5]))
    assert accepts_keyword(ref, "again") and not accepts_keyword(registry.build("refiner", "none"), "again")


def test_refining_in_parts_runs_the_coarse_then_the_fine_stages(toy_record, scene) -> None:
    img, mask, T_gt = scene
    T0 = _perturb(T_gt, np.array([1.0, 0.3, 0.0]), 12.0, np.array([0.01, -0.005, 0.0]))
    ref = registry.build("refiner", "gs", CFG)
    ref.attach(toy_record)
    coarse = ref.refine(img, K, mask, T0, part="coarse")
    assert [s["size"] for s in coarse.info["stages"]] == [64] and coarse.iterations <= 30
    fine = ref.refine(img, K, mask, coarse.T_cam_obj, part="fine")
    assert [s["size"] for s in fine.info["stages"]] == [128] and fine.iterations <= 20
    whole = ref.refine(img, K, mask, T0)
    # the parts end about where the whole refinement does (the fine part re-centres its
    # increment and restarts Adam, as each stage of the whole does), both near the truth
    r, t = _errors(fine.T_cam_obj, whole.T_cam_obj)
    assert r < 1.5 and t < 0.002, (r, t)
    r0, t0 = _errors(T0, T_gt)
    r1, t1 = _errors(fine.T_cam_obj, T_gt)
    assert r1 < 0.4 * r0 and t1 < 0.4 * t0, (r0, t0, r1, t1)
    assert abs(fine.loss - whole.loss) < 0.1 * whole.loss
    # one stage: 'coarse' runs it, 'fine' only scores the pose
    one = GSRefiner(GSRefinerConfig(sizes=[96], iterations=[6]))
    one.attach(toy_record)
    assert one.refine(img, K, mask, T0, part="coarse").iterations > 0
    scored = one.refine(img, K, mask, T0, part="fine")
    assert scored.iterations == 0 and np.array_equal(scored.T_cam_obj, T0) and np.isfinite(scored.loss)
    with pytest.raises(ConfigError, match="part"):
        ref.refine(img, K, mask, T0, part="middle")
    assert accepts_keyword(ref, "part") and not accepts_keyword(registry.build("refiner", "none"), "part")


def test_silhouette_loss_weighs_opacity_outside_the_mask() -> None:
    m = torch.zeros(16, 16, dtype=torch.float64)
    m[4:12, 4:12] = 1
    spill = m.clone()
    spill[4:12, 12:14] = 1  # 16 px rendered outside the mask
    hole = m.clone()
    hole[4:12, 4:6] = 0  # 16 px of mask left uncovered
    denom = float(m.sum()) + 1.0
    assert float(silhouette_loss(spill, m)) == pytest.approx(16 / denom)
    assert float(silhouette_loss(spill, m, 0.25)) == pytest.approx(0.25 * 16 / denom)
    assert float(silhouette_loss(hole, m, 0.25)) == pytest.approx(16 / denom)
    a = torch.rand(8, 8, dtype=torch.float64, requires_grad=True)
    soft = torch.rand(8, 8, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda x: silhouette_loss(x, soft, 0.25), (a,))


def test_outside_weights_are_one_within_the_band_and_the_loss_takes_them() -> None:
    m = np.zeros((16, 16), np.float32)
    m[4:12, 4:12] = 1.0
    assert (outside_weights(m, 0.25, 0.0) == 0.25).all()
    w = outside_weights(m, 0.25, 2.0)
    assert w[7, 12] == 1.0 and w[7, 13] == 1.0 and w[7, 15] == 0.25  # 1 and 2 px outside; 4 px outside
    assert w[4:12, 4:12].min() == 1.0
    assert (outside_weights(np.zeros((8, 8), np.float32), 0.25, 2.0) == 0.25).all()  # no mask: nothing near it
    a = torch.rand(16, 16)
    mt = torch.from_numpy(m)
    flat = torch.from_numpy(outside_weights(m, 0.25, 0.0))
    assert float(silhouette_loss(a, mt, flat)) == pytest.approx(float(silhouette_loss(a, mt, 0.25)))
    assert float(silhouette_loss(a, mt, torch.from_numpy(w))) > float(silhouette_loss(a, mt, 0.25))
    with pytest.raises(ConfigError, match="silhouette_band_px"):
        GSRefinerConfig(silhouette_band_px=-1.0).check()


def test_band_removes_the_asymmetric_silhouette_terms_pull_towards_the_camera(toy_record, scene) -> None:
    img, mask, T_gt = scene
    depth = {}
    for band in (0.0, 2.0):
        ref = GSRefiner(GSRefinerConfig(sizes=[128], iterations=[60], silhouette_band_px=band, photometric_weight=0.0,
                                        edge_weight=0.0, patience=60))
        ref.attach(toy_record)
        out = []
        for dz in (-0.03, 0.03):
            T0 = T_gt.copy()
            T0[:3, 3] *= 1.0 + dz
            T = ref.refine(img, K, mask, T0).T_cam_obj
            out.append(float(np.linalg.norm(T[:3, 3]) / np.linalg.norm(T_gt[:3, 3]) - 1.0))
        depth[band] = out
    # silhouette term alone, from 3 % nearer and 3 % farther: the asymmetric border ends ~1 % nearer
    # (measured -0.98 / -0.86 %), the band within 0.1 %
    assert max(depth[0.0]) < -0.005 and max(abs(x) for x in depth[2.0]) < 0.003, depth


def test_outside_weight_keeps_the_pose_behind_an_occluder(toy_record, scene) -> None:
    img, mask, T_gt = scene
    ys, xs = np.nonzero(mask)
    occluded = mask.copy()
    occluded[:, : int(np.percentile(xs, 20))] = False  # an occluder hides the left fifth of the object
    errors = {}
    for w in (1.0, 0.25):
        ref = GSRefiner(GSRefinerConfig(sizes=[128], iterations=[30], silhouette_outside_weight=w))
        ref.attach(toy_record)
        errors[w] = _errors(ref.refine(img, K, occluded, T_gt).T_cam_obj, T_gt)
    # symmetric (1.0): the object slides off the occluder (~0.2 diameters); 0.25: less than half of it
    assert errors[0.25][1] < 0.5 * errors[1.0][1] and errors[0.25][0] < errors[1.0][0], errors
    with pytest.raises(ConfigError, match="silhouette_outside_weight"):
        GSRefinerConfig(silhouette_outside_weight=0.0).check()
