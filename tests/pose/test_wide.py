"""The pipeline's wide search: retrieval matches in other basins for a pose that fits poorly."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.errors import ConfigError
from pgpose.eval.metrics import re
from pgpose.initializers.base import InitResult
from pgpose.pose import PosePipeline, cut, mask_bbox
from pgpose.pose.toy import render_view
from pgpose.pose.wide import distinct_poses
from pgpose.templates import load_templates

FAST = ["refiner.sizes=[64]", "refiner.iterations=[6]"]


def _turn(axis: int, deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    i, j = [k for k in range(3) if k != axis]
    S = np.eye(4)
    S[i, i] = S[j, j] = np.cos(a)
    S[i, j], S[j, i] = -np.sin(a), np.sin(a)
    return S


@pytest.fixture(scope="module")
def crop(toy_record):
    """A working crop of the toy box seen as template 9 sees it, its mask and true pose."""
    tpl = load_templates(toy_record)
    T = tpl.T_cam_obj[9].copy()
    K = np.array([[300.0, 0, 80.0], [0, 300.0, 80.0], [0, 0, 1]])
    bg = np.random.default_rng(1).integers(60, 120, (160, 160, 3)).astype(np.uint8)
    img, mask = render_view(toy_record.gaussians, K, T, 160, 160, background=bg)
    pipe = PosePipeline(toy_record, "pgs+retrieval+gs", query_segmenter="dataset", overrides=FAST)
    c = pipe.crop_for(K, mask_bbox(mask))
    return pipe, cut(img, c), c.K, cut(mask, c), T


def test_rotation_distance_and_distinct_poses() -> None:
    T0, T30, T40, T90 = np.eye(4), _turn(2, 30.0), _turn(2, 40.0), _turn(0, 90.0)
    assert re(T0[:3, :3], T30[:3, :3]) == pytest.approx(30.0)
    assert re(T30[:3, :3], T30[:3, :3]) == pytest.approx(0.0, abs=1e-5)
    poses = [T0, T30, T40, T90]
    assert distinct_poses(poses, [], 25.0, 8) == [0, 1, 3]  # 40 lies 10 degrees from 30
    assert distinct_poses(poses, [T0], 25.0, 8) == [1, 3]  # nothing near an avoided pose
    assert distinct_poses(poses, [], 25.0, 2) == [0, 1]  # at most k, best first
    assert distinct_poses(poses, [], 0.0, 8) == [0, 1, 2, 3]


def test_a_pose_in_the_wrong_basin_is_replaced_by_a_retrieval_match(crop) -> None:
    pipe, ci, K, cm, T = crop
    wrong_start = T @ _turn(0, 90.0)  # the box tipped onto another face: not one of its symmetries
    init = InitResult(wrong_start, "pnp")
    wrong = pipe.refiner.refine(ci, K, cm, wrong_start)
    wrong.info = {"from": "pnp"}
    out, quality = pipe._wide_search(ci, K, cm, init, wrong, pipe._quality(ci, K, cm, wrong))
    relit = quality["relit"]
    info = out.summary()["wide_search"]
    assert info["relit"] > pipe.settings.wide_relit or info["iou"] < pipe.settings.wide_iou
    assert 1 <= info["candidates"] <= pipe.settings.wide_search
    assert info["tried"]["kept"] and out.info["from"].startswith("wide")
    assert out.loss < wrong.loss and relit <= info["relit"] - pipe.settings.wide_relit_margin
    assert re(out.T_cam_obj[:3, :3], T[:3, :3]) < 10.0
    assert len(info["hypotheses"]) == info["candidates"]  # every candidate's refined loss and pose
    assert out.iterations > wrong.iterations  # the search's steps count with the pose's


def test_a_pose_that_fits_is_left_alone(crop) -> None:
    pipe, ci, K, cm, T = crop
    right = pipe.refiner.refine(ci, K, cm, T)
    right.info = {"from": "pnp"}
    given = pipe._quality(ci, K, cm, right)
    out, quality = pipe._wide_search(ci, K, cm, InitResult(T, "pnp"), right, given)
    assert out is right and "wide_search" not in out.info and quality is given
    off = PosePipeline(pipe.record, "pgs+retrieval+gs", query_segmenter="dataset",
                       overrides=[*FAST, "pipeline.wide_search=0"])
    wrong = off.refiner.refine(ci, K, cm, T @ _turn(0, 90.0))
    q = off._quality(ci, K, cm, wrong)
    assert off._wide_search(ci, K, cm, InitResult(T, "pnp"), wrong, q) == (wrong, q)
    with pytest.raises(ConfigError, match="wide_search"):
        PosePipeline(pipe.record, "full", overrides=["pipeline.wide_search=-1"])
