"""`pgpose pose` through the real CLI entry point, on a toy record in a temporary store."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from pgpose.cli.main import main

from pgpose.pose.toy import render_view, write_toy_record
from pgpose.record import RecordStore
from pgpose.templates import TemplatesConfig, look_at

K = np.array([[300.0, 0, 80.0], [0, 300.0, 62.0], [0, 0, 1]])
FAST = ["--set", "refiner=none"]


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("pose_cli")
    store = RecordStore(root / "store")
    rec = write_toy_record(store.path_for("toybox", "toy-1"), per_metre=250.0, templates=TemplatesConfig(count=24, size=64))
    imgs, masks, kdir = root / "img", root / "mask", root / "K"
    for d in (imgs, masks, kdir):
        d.mkdir()
    for i, eye in enumerate(([0.25, 0.1, 0.2], [-0.2, 0.2, 0.15])):
        T = look_at(np.array(eye), np.zeros(3), np.array([0.0, 0, 1]))
        img, m = render_view(rec.gaussians, K, T, 160, 128, background=np.full((128, 160, 3), 90, np.uint8))
        cv2.imwrite(str(imgs / f"{i}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(masks / f"{i}.png"), m.astype(np.uint8) * 255)
        np.savetxt(kdir / f"{i}.txt", K)
    (root / "K.txt").write_text("\n".join(" ".join(f"{v:.6f}" for v in row) for row in K))
    (root / "intrinsics.txt").write_text(f"fx: {K[0, 0]}\nfy: {K[1, 1]}\ncx: {K[0, 2]}\ncy: {K[1, 2]}\n")
    (root / "bad_K.txt").write_text("1 0 0\n0 1 0\n")
    (root / "broken.png").write_bytes(b"not a png")
    # a view at the record's own reference size and intrinsics (128 x 128), for runs without --intrinsics
    ref = root / "ref"
    ref.mkdir()
    T = look_at(np.array([0.25, 0.1, 0.2]), np.zeros(3), np.array([0.0, 0, 1]))
    img, m = render_view(rec.gaussians, rec.meta.intrinsics, T, 128, 128, background=np.full((128, 128, 3), 90, np.uint8))
    cv2.imwrite(str(ref / "0.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(ref / "0_mask.png"), m.astype(np.uint8) * 255)
    return {"root": root, "store": str(root / "store"), "imgs": imgs, "masks": masks, "kdir": kdir, "ref": ref}


def _run(capsys, args: list[str]) -> tuple[int, list[dict], str]:
    rc = main(["pose", *args])
    out = capsys.readouterr()
    rows = [json.loads(line) for line in out.out.splitlines() if line.startswith("{")]
    assert "Traceback" not in out.err
    return rc, rows, out.err


@pytest.mark.parametrize("kform", ["folder", "file", "onepose"])
def test_json_output_and_intrinsics_forms(setup, capsys, kform) -> None:
    kpath = {"folder": setup["kdir"], "file": setup["root"] / "K.txt", "onepose": setup["root"] / "intrinsics.txt"}[kform]
    rc, rows, err = _run(capsys, [str(setup["imgs"]), "--object", "toybox", "--store", setup["store"], "--json",
                                  "--intrinsics", str(kpath), "--mask-dir", str(setup["masks"]), *FAST])
    assert rc == 0 and len(rows) == 2
    for row in rows:
        assert set(row) >= {"image", "T_cam_obj", "status", "initializer", "refiner", "timings"}
        assert row["status"] == "ok" and np.asarray(row["T_cam_obj"]).shape == (4, 4)
        assert row["initializer"]["name"] == "retrieval" and "inliers" in row["initializer"]
        assert row["refiner"]["name"] == "none" and "final_loss" in row["refiner"] and "iterations" in row["refiner"]
        assert {"segmentation", "crop", "init", "refine"} <= set(row["timings"])
    assert "using the newest record" in err


def test_overlays_and_default_intrinsics(setup, capsys, tmp_path) -> None:
    masks = tmp_path / "masks"
    masks.mkdir()
    (masks / "0.png").write_bytes((setup["ref"] / "0_mask.png").read_bytes())
    rc, rows, err = _run(capsys, [str(setup["ref"] / "0.png"), "--object", "toybox", "--store", setup["store"],
                                  "--mask-dir", str(masks), "--out", str(tmp_path / "ov"), *FAST])
    assert rc == 0 and (tmp_path / "ov" / "0.png").is_file()
    assert "reference intrinsics" in err


def test_default_intrinsics_refuse_an_image_of_another_size(setup, capsys) -> None:
    """The record's reference K describes its 128 x 128 frames, not a 160 x 128 image."""
    rc, rows, err = _run(capsys, [str(setup["imgs"] / "0.png"), "--object", "toybox", "--store", setup["store"],
                                  "--json", "--mask-dir", str(setup["masks"]), *FAST])
    assert rc == 2 and rows[0]["T_cam_obj"] is None
    assert "160x128" in rows[0]["status"] and "128x128" in rows[0]["status"] and "--intrinsics" in rows[0]["status"]


def test_overlays_of_images_with_the_same_stem_do_not_overwrite_each_other(setup, capsys, tmp_path) -> None:
    from pgpose.cli.pose import overlay_names

    other = tmp_path / "other"
    other.mkdir()
    (other / "0.png").write_bytes((setup["imgs"] / "0.png").read_bytes())
    rc, rows, _ = _run(capsys, [str(setup["imgs"] / "0.png"), str(other / "0.png"), "--object", "toybox", "--store",
                                setup["store"], "--json", "--intrinsics", str(setup["root"] / "K.txt"), "--mask-dir",
                                str(setup["masks"]), "--out", str(tmp_path / "ov"), *FAST])
    assert rc == 0 and sorted(p.name for p in (tmp_path / "ov").iterdir()) == ["img_0.png", "other_0.png"]
    assert overlay_names([tmp_path / "a.png", tmp_path / "a.jpg", tmp_path / "b.png"]) == ["a_png", "a_jpg", "b"]


def test_the_dataset_segmenter_needs_mask_dir(setup, capsys) -> None:
    rc, _, err = _run(capsys, [str(setup["imgs"]), "--object", "toybox", "--store", setup["store"],
                               "--segmenter", "dataset"])
    assert rc == 2 and "--mask-dir" in err


def test_out_must_be_a_folder(setup, capsys, tmp_path) -> None:
    (tmp_path / "file").write_text("x")
    rc, _, err = _run(capsys, [str(setup["imgs"]), "--object", "toybox", "--store", setup["store"],
                               "--out", str(tmp_path / "file"), "--mask-dir", str(setup["masks"]), *FAST])
    assert rc == 2 and "must be a folder" in err


def test_gs_refiner_runs_from_the_cli(setup, capsys) -> None:
    rc, rows, _ = _run(capsys, [str(setup["imgs"] / "1.png"), "--object", "toybox", "--store", setup["store"], "--json",
                                "--intrinsics", str(setup["root"] / "K.txt"), "--mask-dir", str(setup["masks"]),
                                "--set", "refiner.sizes=[64]", "--set", "refiner.iterations=[3]"])
    assert rc == 0 and rows[0]["refiner"]["name"] == "gs" and rows[0]["refiner"]["iterations"] <= 3


def test_unreadable_image_is_a_status(setup, capsys) -> None:
    args = ["--object", "toybox", "--store", setup["store"], "--json", "--mask-dir", str(setup["masks"]),
            "--intrinsics", str(setup["root"] / "K.txt"), *FAST]
    rc, rows, _ = _run(capsys, [str(setup["root"] / "broken.png"), *args])
    # nothing estimated, and only because of the input: exit code 2, the reason in the JSON
    assert rc == 2 and "not a readable image" in rows[0]["status"] and rows[0]["T_cam_obj"] is None
    rc, rows, _ = _run(capsys, [str(setup["root"] / "typo.png"), *args])
    assert rc == 2 and "image file not found" in rows[0]["status"]
    rc = main(["pose", str(setup["root"] / "typo.png"), *[a for a in args if a != "--json"]])
    out = capsys.readouterr()
    assert rc == 2 and "image file not found" in out.err and out.out == ""  # without --json: on stderr
    rc, rows, _ = _run(capsys, [str(setup["root"] / "broken.png"), str(setup["imgs"] / "0.png"), *args])
    assert rc == 0 and [r["T_cam_obj"] is None for r in rows] == [True, False]


def test_object_not_found_is_a_status(setup, capsys, tmp_path) -> None:
    cv2.imwrite(str(tmp_path / "0.png"), np.zeros((128, 160), np.uint8))
    rc, rows, _ = _run(capsys, [str(setup["imgs"] / "0.png"), "--object", "toybox", "--store", setup["store"], "--json",
                                "--intrinsics", str(setup["root"] / "K.txt"), "--mask-dir", str(tmp_path), *FAST])
    assert rc == 1 and "not found" in rows[0]["status"]


def test_unknown_object_lists_known(setup, capsys) -> None:
    rc, _, err = _run(capsys, [str(setup["imgs"]), "--object", "teapot", "--store", setup["store"]])
    assert rc == 2 and "teapot" in err and "toybox" in err


def test_bad_K_file(setup, capsys) -> None:
    rc, _, err = _run(capsys, [str(setup["imgs"]), "--object", "toybox", "--store", setup["store"],
                               "--intrinsics", str(setup["root"] / "bad_K.txt")])
    assert rc == 2 and "3x3" in err


def test_variant_needs_its_representation(setup, capsys) -> None:
    # the toy store holds a record of representation 'toy' only: a pgs variant must not run on it
    rc, rows, err = _run(capsys, [str(setup["imgs"] / "0.png"), "--object", "toybox", "--store", setup["store"], "--json",
                                  "--variant", "no-refiner", "--intrinsics", str(setup["root"] / "K.txt"),
                                  "--mask-dir", str(setup["masks"]), *FAST])
    assert rc == 2 and rows == []
    assert "representation 'pgs'" in err and "'toy'" in err and "pgpose build" in err and "Traceback" not in err


def test_variant_picks_a_record(setup, capsys, tmp_path) -> None:
    store = tmp_path / "store"
    shutil.copytree(setup["store"], store)
    meta_path = store / "toybox" / "toy-1" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["variant"]["components"]["representation"] = "pgs"  # as if built for another pgs variant
    meta_path.write_text(json.dumps(meta))
    rc, rows, err = _run(capsys, [str(setup["imgs"] / "0.png"), "--object", "toybox", "--store", str(store), "--json",
                                  "--variant", "no-refiner", "--intrinsics", str(setup["root"] / "K.txt"),
                                  "--mask-dir", str(setup["masks"]), *FAST])
    assert rc == 0 and "no record built for variant 'no-refiner'; using the newest 'pgs' record" in err


def test_without_a_variant_the_full_record_before_a_newer_one(setup, capsys, tmp_path) -> None:
    from pgpose.build import apply_profile, record_key

    store = tmp_path / "store"
    full_key = record_key(*apply_profile("full", "quick"))
    shutil.copytree(Path(setup["store"]) / "toybox" / "toy-1", store / "toybox" / full_key)
    shutil.copytree(Path(setup["store"]) / "toybox" / "toy-1", store / "toybox" / "toy-2")
    meta_path = store / "toybox" / "toy-2" / "meta.json"  # an ablation row built after it
    meta_path.write_text(json.dumps({**json.loads(meta_path.read_text()), "created": "2999-01-01T00:00:00+00:00"}))
    rc, rows, err = _run(capsys, [str(setup["imgs"] / "0.png"), "--object", "toybox", "--store", str(store), "--json",
                                  "--intrinsics", str(setup["root"] / "K.txt"), "--mask-dir", str(setup["masks"]),
                                  *FAST])
    err = err.replace("\n", "")  # the console wraps long paths
    assert rc == 0 and f"using the quick-profile record of variant 'full': {store / 'toybox' / full_key}" in err


def _onepose_sequence(setup, root) -> tuple:
    """Image 0 laid out as a OnePose sequence: color/0.png with its own K in intrin_ba/0.txt."""
    seq = root / "toybox-2"
    (seq / "color").mkdir(parents=True)
    (seq / "intrin_ba").mkdir()
    (seq / "color" / "0.png").write_bytes((setup["imgs"] / "0.png").read_bytes())
    np.savetxt(seq / "intrin_ba" / "0.txt", K)
    return seq, seq / "color" / "0.png"


def test_onepose_intrinsics_beside_the_image_are_used(setup, capsys, tmp_path) -> None:
    seq, img = _onepose_sequence(setup, tmp_path)
    rc, rows, err = _run(capsys, [str(img), "--object", "toybox", "--store", setup["store"], "--json",
                                  "--mask-dir", str(setup["masks"]), *FAST])
    # without intrin_ba/0.txt the record's 128 x 128 K would be refused for this 160 x 128 image
    assert rc == 0 and rows[0]["status"] == "ok" and rows[0]["intrinsics"] == str(seq / "intrin_ba" / "0.txt")
    assert "OnePose intrinsics beside each image" in err
    # the same image given its K explicitly reports that file
    rc, rows, _ = _run(capsys, [str(img), "--object", "toybox", "--store", setup["store"], "--json",
                                "--intrinsics", str(setup["root"] / "K.txt"), "--mask-dir", str(setup["masks"]), *FAST])
    assert rc == 0 and rows[0]["intrinsics"] == str(setup["root"] / "K.txt")


def test_a_sequence_folder_points_to_its_images(setup, capsys, tmp_path) -> None:
    seq, _ = _onepose_sequence(setup, tmp_path)
    rc, _, err = _run(capsys, [str(seq), "--object", "toybox", "--store", setup["store"]])
    assert rc == 2 and "color/" in err and str(seq / "color") in err


def test_a_principal_point_outside_the_image_is_flagged(setup, capsys, tmp_path) -> None:
    far = K.copy()
    far[0, 2], far[1, 2] = 458.0, 353.0  # a 960 x 720 frame's K given for a 160 x 128 image
    np.savetxt(tmp_path / "K_full.txt", far)
    rc, rows, err = _run(capsys, [str(setup["imgs"] / "0.png"), "--object", "toybox", "--store", setup["store"], "--json",
                                  "--intrinsics", str(tmp_path / "K_full.txt"), "--mask-dir", str(setup["masks"]), *FAST])
    assert rc == 0 and any("principal point (458.0, 353.0) lies outside the 160x128 image" in n for n in rows[0]["notes"])
    assert "principal point" in err
    rc, rows, _ = _run(capsys, [str(setup["imgs"] / "0.png"), "--object", "toybox", "--store", setup["store"], "--json",
                                "--intrinsics", str(setup["root"] / "K.txt"), "--mask-dir", str(setup["masks"]), *FAST])
    assert not any("principal point" in n for n in rows[0]["notes"])


def test_a_missing_store_is_named(capsys, tmp_path) -> None:
    (tmp_path / "img.png").write_bytes(b"")
    rc, _, err = _run(capsys, [str(tmp_path / "img.png"), "--object", "box", "--store", str(tmp_path / "nostore")])
    assert rc == 2 and "no record store here" in err and "--store" in err
    (tmp_path / "afile").write_text("x")
    rc, _, err = _run(capsys, [str(tmp_path / "img.png"), "--object", "box", "--store", str(tmp_path / "afile")])
    assert rc == 2 and "is a file, not a folder" in err


def test_an_empty_K_file_says_so(setup, capsys, tmp_path) -> None:
    (tmp_path / "K.txt").write_text("")
    rc, _, err = _run(capsys, [str(setup["imgs"]), "--object", "toybox", "--store", setup["store"],
                               "--intrinsics", str(tmp_path / "K.txt")])
    assert rc == 2 and "the file is empty" in err
    (tmp_path / "K.txt").write_text("1 0 0\n0 1 0\n0 0 2\n")
    rc, _, err = _run(capsys, [str(setup["imgs"]), "--object", "toybox", "--store", setup["store"],
                               "--intrinsics", str(tmp_path / "K.txt")])
    assert rc == 2 and err.count(str(tmp_path / "K.txt")) == 1 and "last row of K" in err
