"""`pgpose eval --images full`: the test frames' full camera frames with the sequences' K."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pgpose.data.onepose import read_object
from pgpose.errors import ConfigError, DataError
from pgpose.eval.runner import EvalSettings, eval_frames, full_frame, run_digest
from pgpose.eval.session import run_eval
from pgpose.record import RecordStore


def test_a_full_frame_is_the_crops_camera_frame(tiny_object):
    obj = read_object(tiny_object)
    seq = obj.tests[0]
    crop = seq.frames[0]
    full = full_frame(seq, crop)
    assert full.image_path == crop.full_image_path and full.image_path.parent.name == "color_full"
    np.testing.assert_array_equal(full.K, seq.full_K)
    np.testing.assert_array_equal(full.T_cam_obj, crop.T_cam_obj)  # a crop changes K, never the camera
    assert full.mask_path is None and full.reproj_box is None  # those are of the crop
    assert full.image().shape[1::-1] == tuple(seq.full_size)
    pairs = eval_frames(obj, EvalSettings(images="full", max_frames=1))
    assert [(s.name, f.image_path) for s, f in pairs] == [(s.name, s.frames[0].full_image_path) for s in obj.tests]


def test_full_frames_need_learned_masks_and_a_known_choice():
    with pytest.raises(ConfigError, match="masks are of the crops"):
        EvalSettings(images="full", query_masks="dataset")
    with pytest.raises(ConfigError, match="'ful' unknown"):
        EvalSettings(images="ful")


def test_missing_full_frames_are_named_before_any_build(tiny_object, tmp_path):
    root = tmp_path / "data"
    obj = shutil.copytree(tiny_object, root / tiny_object.name)
    seq = next(p for p in obj.iterdir() if p.name.endswith("-2"))
    (seq / "intrinsics.txt").unlink()
    store = tmp_path / "store"
    with pytest.raises(DataError, match="full camera frames' intrinsics") as e:
        run_eval(root, EvalSettings(images="full", profile="quick"), RecordStore(store), tmp_path / "out")
    assert e.value.path == seq / "intrinsics.txt"
    assert not store.exists() or not any(store.rglob("meta.json"))  # nothing was built


def test_the_journal_key_tells_full_frames_from_crops():
    from pgpose.variants import resolve

    a = resolve("full").to_dict()
    crops = run_digest(a, "pgs-0123456789", "learned")
    assert crops == run_digest(a, "pgs-0123456789", "learned", "crops")  # the crops' keys as before
    assert run_digest(a, "pgs-0123456789", "learned", "full") != crops


def test_eval_of_full_frames_scores_them_in_the_full_frames_camera(tiny_object, tiny_overrides, tmp_path):
    store = RecordStore(tmp_path / "store")
    out = tmp_path / "out"
    res = run_eval(tiny_object.parent, EvalSettings(images="full", overrides=tiny_overrides(), profile="quick",
                                                    workers=1, overlays=1), store, out)
    seq = read_object(tiny_object).tests[0]
    assert res["rows"] and all("color_full" in r["image"] for r in res["rows"])
    assert all(np.allclose(r["K"], seq.full_K) for r in res["rows"])
    payload = json.loads((out / "results.json").read_text())
    assert payload["settings"]["images"] == "full"
    assert "full camera frames" in (out / "results.md").read_text()
