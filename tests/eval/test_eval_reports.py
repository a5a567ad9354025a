"""Evaluation bookkeeping: the resumable journal, Table-1 summaries over seeds, result files, BOP CSV."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from pgpose.eval.report import bop_csv, confidence_markdown, rows_csv, table1_markdown, write_eval
from pgpose.eval.runner import RATE_KEYS, Journal, frame_subset, summarize


def _row(obj: str, seed: int, frame: int, ok_init: bool, ok_ref: bool, status: str = "ok") -> dict:
    T = np.eye(4)
    T[:3, 3] = [0.01 * frame, -0.02, 0.5]

    def errs(ok: bool) -> dict:
        return {"adds": 0.001 if ok else 0.1, "re_deg": 1.0, "te_cm": 0.5, "proj2d_px": 2.0,
                **{k: ok for k in RATE_KEYS}}

    return {"key": f"full|{obj}|{seed}|{obj}-2|{frame}", "variant": "full", "object": obj, "seed": seed,
            "sequence": f"{obj}-2", "frame": frame, "status": status, "diameter": 0.2,
            "T_est": T.tolist() if status == "ok" else None, "init": errs(ok_init) if status == "ok" else None,
            "refined": errs(ok_ref) if status == "ok" else None, "timings": {"init": 0.1, "refine": 1.0, "total": 1.2}}


ROWS = [_row("box", 0, 0, True, True), _row("box", 0, 1, False, True), _row("mug", 0, 0, False, False),
        _row("mug", 0, 1, False, False, status="object not found in the image"),
        _row("box", 1, 0, True, True), _row("box", 1, 1, False, False), _row("mug", 1, 0, True, True),
        _row("mug", 1, 1, False, False)]


def test_summary_rates_mean_and_std_over_seeds() -> None:
    s = summarize(ROWS)
    box = s["objects"]["box"]["refined/adds_0.1d"]
    assert box == {"mean": pytest.approx(75.0), "std": pytest.approx(25.0)}  # 100 % and 50 %
    assert s["objects"]["mug"]["failed"] == 1 and s["objects"]["mug"]["frames"] == 2
    # the average is taken per seed over objects, then mean +- std over seeds
    assert s["average"]["refined/adds_0.1d"]["mean"] == pytest.approx(np.mean([(100 + 0) / 2, (50 + 50) / 2]))
    assert s["objects"]["box"]["median_s/refine"] == pytest.approx(1.0)
    md = table1_markdown(s, "full", 2)
    assert "| full init |" in md and "75.0 ± 25.0" in md
    assert "symmetric" not in md and not s["objects"]["box"]["symmetric"]


def test_table_says_how_a_symmetric_object_is_scored() -> None:
    rows = [{**r, "symmetric": r["object"] == "mug"} for r in ROWS]
    s = summarize(rows)
    assert s["objects"]["mug"]["symmetric"] and not s["objects"]["box"]["symmetric"]
    assert "mug: symmetric" in table1_markdown(s, "full", 2)


def test_bop_csv_format() -> None:
    text = bop_csv(ROWS, {"box": 1, "mug": 2}, seed=0)
    lines = list(csv.reader(io.StringIO(text)))
    assert lines[0] == ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"]
    assert len(lines) == 1 + 3  # seed 0, frames with an estimate
    scene, im, obj, score, R, t, tm = lines[2]
    assert (scene, im, obj, float(score)) == ("2", "1", "1", 1.0)
    np.testing.assert_allclose(np.array(R.split(), float).reshape(3, 3), np.eye(3))
    np.testing.assert_allclose(np.array(t.split(), float), [10.0, -20.0, 500.0])  # millimetres
    assert float(tm) == pytest.approx(1.2)


def test_confidence_table_and_bop_score() -> None:
    rows = [dict(r) for r in ROWS]
    for r, q in zip(rows, [0.1, 0.25, 0.6, None, 0.15, 0.4, 0.2, 0.9], strict=True):
        if q is not None:
            r["quality"] = {"relit": q, "silhouette_iou": 0.9}
    md = confidence_markdown(rows, cuts=(0.3,))
    # at 0.3: frames 0.1, 0.25, 0.15, 0.2 kept (4 of 8), all right; 4 right poses in all
    assert "| 0.3 | 50.0 | 100.0 | 100.0 |" in md
    assert "| any | 87.5 | 57.1 | 100.0 |" in md  # 7 scored poses, 4 of them right
    assert confidence_markdown(ROWS) == ""  # no scores, no table
    lines = list(csv.reader(io.StringIO(bop_csv(rows, {"box": 1, "mug": 2}, seed=0))))
    assert [float(x[3]) for x in lines[1:]] == pytest.approx([0.9, 0.75, 0.4])
    header = next(csv.reader(io.StringIO(rows_csv(rows))))
    assert header[-2:] == ["quality_relit", "quality_silhouette_iou"]


def test_rows_csv_and_written_results(tmp_path) -> None:
    rows = list(csv.DictReader(io.StringIO(rows_csv(ROWS))))
    assert len(rows) == len(ROWS) and rows[0]["time_refine"] == "1.0" and rows[3]["refined_adds"] == ""
    settings = {"variant": "full", "seeds": [0, 1]}
    paths = write_eval(tmp_path, ROWS, summarize(ROWS), [], {"name": "full"}, settings, {"box": 1, "mug": 2})
    names = {p.name for p in paths}
    assert {"results.json", "results.csv", "results.md", "bop.csv", "variant.json", "adds_curve.png", "per_object.png"} <= names
    payload = json.loads((tmp_path / "results.json").read_text())
    assert len(payload["frames"]) == len(ROWS) and payload["variant"] == {"name": "full"}
    assert (tmp_path / "adds_curve.png").read_bytes()[:4] == b"\x89PNG"


def test_journal_resumes_and_skips_a_cut_line(tmp_path) -> None:
    j = Journal(tmp_path / "journal.jsonl")
    j.add(ROWS[0])
    j.add(ROWS[1])
    with open(tmp_path / "journal.jsonl", "a") as f:
        f.write('{"key": "cut by a kill')  # an interrupted write
    again = Journal(tmp_path / "journal.jsonl")
    assert set(again.done) == {ROWS[0]["key"], ROWS[1]["key"]}


def test_frame_subset() -> None:
    assert frame_subset(5, 0) == [0, 1, 2, 3, 4] and frame_subset(3, 10) == [0, 1, 2]
    assert frame_subset(30, 4) == [0, 10, 19, 29]


def test_best_hypothesis_is_the_pose_closest_to_the_truth() -> None:
    from pgpose.eval.runner import best_hypothesis

    pts = np.random.default_rng(0).uniform(-0.05, 0.05, (200, 3))
    K = np.array([[500.0, 0, 64], [0, 500.0, 64], [0, 0, 1]])
    T_gt = np.eye(4)
    T_gt[:3, 3] = [0.0, 0.0, 0.6]
    far, near = T_gt.copy(), T_gt.copy()
    far[2, 3] += 0.05
    near[2, 3] += 0.002
    best = best_hypothesis([far, None, near.tolist()], T_gt, pts, K, 0.17, False)
    assert best["hypothesis"] == 2 and best["adds_0.1d"] and best["adds"] == pytest.approx(0.002)
    assert best_hypothesis([None, None], T_gt, pts, K, 0.17, False) is None


def test_best_hypothesis_rows_where_every_frame_has_them() -> None:
    rows = [dict(r) for r in ROWS]
    assert "init_best/adds_0.1d" not in summarize(rows)["average"]  # older journals: no such rows
    assert "best hypothesis" not in table1_markdown(summarize(rows), "full", 2)
    for r in rows:
        r["init_best"] = None if r["init"] is None else {**r["init"], "adds_0.1d": True, "hypothesis": 1}
        r["refined_best"] = r["refined"] and {**r["refined"], "hypothesis": 0}
    s = summarize(rows)
    # every frame with a pose has a right hypothesis: 100 % of the box, the mug's lost frame stays lost
    assert s["objects"]["box"]["init_best/adds_0.1d"]["mean"] == pytest.approx(100.0)
    assert s["objects"]["mug"]["init_best/adds_0.1d"]["mean"] == pytest.approx(75.0)
    assert s["average"]["refined_best/adds_0.1d"] == s["average"]["refined/adds_0.1d"]
    md = table1_markdown(s, "full", 2)
    assert "| full init, best hypothesis |" in md and "| full refined, best hypothesis |" in md
    table = list(csv.DictReader(io.StringIO(rows_csv(rows))))
    assert table[0]["init_best_hypothesis"] == "1" and table[3]["init_best_adds"] == ""


def test_eval_settings_are_checked_before_any_work() -> None:
    from pgpose.errors import ConfigError
    from pgpose.eval.runner import EvalSettings

    with pytest.raises(ConfigError, match="at least one seed"):
        EvalSettings(seeds=[])
    with pytest.raises(ConfigError, match="'datset' unknown"):
        EvalSettings(query_masks="datset")


def test_the_journal_key_names_the_settings() -> None:
    """A run with other settings into the same folder does not take the earlier run's rows."""
    from pgpose.eval.runner import run_digest
    from pgpose.variants import resolve

    a = resolve("full").to_dict()
    b = resolve("full", ["pipeline.mask_rounds=0"]).to_dict()
    base = run_digest(a, "pgs-0123456789", "learned")
    assert base == run_digest(resolve("full").to_dict(), "pgs-0123456789", "learned")
    assert len({base, run_digest(b, "pgs-0123456789", "learned"), run_digest(a, "pgs-0123456789-s1", "learned"),
                run_digest(a, "pgs-0123456789", "dataset")}) == 4


def test_bop_object_ids_come_from_the_folder_names(tmp_path) -> None:
    from types import SimpleNamespace

    from pgpose.eval.session import object_ids

    objs = [SimpleNamespace(name="mug", object_id="0003"), SimpleNamespace(name="box", object_id="0001")]
    assert object_ids(objs) == {"mug": 3, "box": 1}
    assert object_ids([SimpleNamespace(name="a", object_id="x"), SimpleNamespace(name="b", object_id="y")]) == \
        {"a": 1, "b": 2}
