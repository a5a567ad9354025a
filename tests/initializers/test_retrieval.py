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
