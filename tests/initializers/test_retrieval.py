"""The ``retrieval`` initialiser on the toy record."""

from __future__ import annotations

import numpy as np
import pytest
from helpers_init import query_view, rot_err_deg

from pgpose import registry


@pytest.fixture(scope="module")
def retrieval(toy_record):
    init = registry.build("initializer", "retrieval")
    init.attach(toy_record)
    return init


@pytest.mark.parametrize(("template", "inplane"), [(4, 0.0), (10, 40.0), (17, -120.0)])
def test_retrieval_finds_template_and_inplane_rotation(toy_record, retrieval, template, inplane) -> None:
    img, mask, K, T = query_view(toy_record, template, inplane)
    res = retrieval.initialize(img, K, mask)
    assert res.name == "retrieval" and res.fallback is None and res.status == "ok"
    assert res.info["template"] == template
    assert abs((res.info["inplane_deg"] + inplane + 180) % 360 - 180) < 4.0  # the turn that undoes the camera roll
    assert rot_err_deg(res.T_cam_obj[:3, :3], T[:3, :3]) < 5.0
    d = np.linalg.norm(T[:3, 3])
    assert np.linalg.norm(res.T_cam_obj[:3, 3] - T[:3, 3]) < 0.05 * d
    assert 0.0 < res.score <= 1.0


def test_retrieval_needs_a_mask(toy_record, retrieval) -> None:
    img, mask, K, _ = query_view(toy_record, 4, 0.0)
    assert "mask" in retrieval.initialize(img, K, None).status
    res = retrieval.initialize(img, K, np.zeros_like(mask))
    assert res.T_cam_obj is None and "empty" in res.status


def test_runner_up_matches_come_as_alternatives(toy_record, retrieval) -> None:
    img, mask, K, _ = query_view(toy_record, 10, 40.0)
    more = registry.build("initializer", "retrieval", alternatives=2)
    more.attach(toy_record)
    best, res = retrieval.initialize(img, K, mask), more.initialize(img, K, mask)
    assert best.alternatives == [] and [a.name for a in res.alternatives] == ["retrieval#2", "retrieval#3"]
    np.testing.assert_allclose(res.T_cam_obj, best.T_cam_obj)  # the best match does not change
    scores = [res.score] + [a.score for a in res.alternatives]
    assert scores == sorted(scores, reverse=True)


def test_pnp_ranks_the_retrieval_runner_ups_too(toy_record) -> None:
    init = registry.build("initializer", "pnp", features="sift", min_inliers=10_000, hypotheses=10,
                          retrieval={"alternatives": 2}, flip_hypotheses=False)
    init.attach(toy_record)
    img, mask, K, _ = query_view(toy_record, 10, 40.0)
    res = init.initialize(img, K, mask)  # PnP fails: retrieval and its runner-ups are ranked
    names = {res.name, *(a.name for a in res.alternatives)}
    assert names == {"retrieval", "retrieval#2", "retrieval#3"} and res.fallback
    assert len(res.info["hypotheses"]) == 3 and all(a.alternatives == [] for a in res.alternatives)


def _dome(size: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """(normals (S, S, 3), mask (S, S)) of a hemisphere seen from the front."""
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    x, y = (xx - size / 2) / (0.4 * size), (yy - size / 2) / (0.4 * size)
    mask = x * x + y * y < 1.0
    z = np.sqrt(np.clip(1.0 - x * x - y * y, 0.0, 1.0))
    return np.where(mask[..., None], np.stack((x, y, -z), -1), 0.0).astype(np.float32), mask


def test_shading_similarity_explains_any_light_on_the_right_normals() -> None:
    import cv2

    from pgpose.initializers.appearance import canvas_affine, mask_frame, shading_basis, shading_similarity

    normal, mask = _dome()
    frame = mask_frame(mask)
    basis, support = shading_basis(normal, mask, frame, size=32)
    assert basis.shape == (32 * 32, 4) and support.shape == (32 * 32,)
    np.testing.assert_allclose(basis.T @ basis, np.eye(4), atol=1e-5)
    assert np.abs(basis[support == 0]).max() < 1e-6
    # the query canvas: the same normals lit by two lights, and noise
    M = canvas_affine(frame, 0.0, 32, 0.9)
    n = np.stack([cv2.warpAffine(normal[..., k], M, (32, 32)) for k in range(3)], -1).reshape(-1, 3)
    lit = [np.clip(0.2 + n @ np.array(light), 0, None) * support for light in ([0.3, -0.4, -0.8], [-0.6, 0.2, -0.5])]
    noise = np.random.default_rng(0).normal(size=32 * 32) * support
    sim = shading_similarity(np.stack([*lit, noise]), basis[None], support[None])
    assert sim.shape == (3, 1)
    assert sim[0, 0] > 0.95 and sim[1, 0] > 0.95 and sim[2, 0] < 0.1
    # a flat face spans the constant alone, which explains nothing beyond the mean
    flat = np.where(mask[..., None], np.array([0.0, 0.0, -1.0], np.float32), 0.0).astype(np.float32)
    fb, fs = shading_basis(flat, mask, frame, size=32)
    assert np.count_nonzero(np.abs(fb).sum(0) > 0) == 1
    assert shading_similarity(lit[0][None], fb[None], fs[None])[0, 0] == pytest.approx(0.0, abs=1e-6)
    assert shading_similarity(np.zeros((1, 32 * 32)), basis[None], support[None])[0, 0] == 0.0


@pytest.mark.parametrize(("template", "inplane"), [(4, 0.0), (10, 40.0)])
def test_retrieval_with_the_shading_term_still_finds_the_view(toy_record, template, inplane) -> None:
    shaded = registry.build("initializer", "retrieval", shading_weight=1.0)
    shaded.attach(toy_record)
    img, mask, K, T = query_view(toy_record, template, inplane)
    res = shaded.initialize(img, K, mask)
    assert res.info["template"] == template
    assert rot_err_deg(res.T_cam_obj[:3, :3], T[:3, :3]) < 5.0
    assert 0.0 < res.score <= 1.0
