"""`pgpose eval` and `pgpose ablate` through the real CLI entry point, on a tiny synthetic object."""

from __future__ import annotations

import csv
import json
import re

from pgpose.cli.main import main


def _overrides(tiny_overrides) -> list[str]:
    return [a for o in tiny_overrides() for a in ("--set", o)]


def test_eval_writes_every_report(tiny_object, tiny_overrides, tmp_path, capsys):
    out = tmp_path / "eval"
    rc = main(["eval", "--data", str(tiny_object.parent), "--profile", "quick", "--store", str(tmp_path / "store"),
               "--out", str(out), "--workers", "1", *_overrides(tiny_overrides)])
    assert rc in (0, None)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    # not a terminal: plain progress lines (stage step/total ... (elapsed)), not a cut-off live display
    assert re.search(r"^\S+ \d+/\d+.* \(\d+ s\)$", err, re.M) and "…" not in err
    for name in ("results.json", "results.csv", "results.md", "bop.csv", "adds_curve.png", "per_object.png"):
        assert (out / name).is_file(), name
    res = json.loads((out / "results.json").read_text())
    assert res["variant"]["components"]["refiner"] == "gs" and len(res["frames"]) >= 2
    for fr in res["frames"]:  # the closest hypothesis is never farther than the pose the pipeline chose
        for tag in ("init", "refined"):
            if fr[tag] is not None:
                assert fr[f"{tag}_best"]["adds"] <= fr[tag]["adds"] + 1e-12 and fr[f"{tag}_best"]["hypothesis"] >= 0
    assert "init_best/adds_0.1d" in res["summary"]["average"]
    assert "best hypothesis" in (out / "results.md").read_text()
    with open(out / "bop.csv") as f:
        reader = csv.reader(f)
        head, rows = next(reader), list(reader)
    assert head == ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"]
    assert all(r[2] == str(int(tiny_object.name.split("-")[0])) for r in rows)  # the folder's id
    # the same command again estimates nothing; other settings into the same folder estimate again
    journal = out / "journal.jsonl"
    n = len(journal.read_text().splitlines())
    for extra, lines in (([], n), (["--set", "pipeline.mask_rounds=0"], 2 * n)):
        rc = main(["eval", "--data", str(tiny_object.parent), "--profile", "quick", "--store", str(tmp_path / "store"),
                   "--out", str(out), "--workers", "1", *_overrides(tiny_overrides), *extra])
        assert rc in (0, None) and len(journal.read_text().splitlines()) == lines
    res = json.loads((out / "results.json").read_text())
    assert len(res["frames"]) == n and res["settings"]["overrides"][-1] == "pipeline.mask_rounds=0"
    assert "profile quick; overrides" in (out / "results.md").read_text()
    assert "`--set pipeline.mask_rounds=0`" in (out / "results.md").read_text()


def test_eval_refuses_an_output_it_cannot_write_before_any_work(tiny_object, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    rc = main(["eval", "--data", str(tiny_object.parent), "--profile", "quick", "--store", str(tmp_path / "store"),
               "--out", str(tmp_path / "file"), "--workers", "1"])
    assert rc == 2 and "must be a folder" in capsys.readouterr().err
    assert not (tmp_path / "store").exists()  # nothing was built


def test_ablate_rows_share_the_record(tiny_object, tiny_overrides, tmp_path, capsys):
    out, store = tmp_path / "ablate", tmp_path / "store"
    rc = main(["ablate", "--data", str(tiny_object.parent), "--variant", "full", "--variant", "no-refiner",
               "--profile", "quick", "--store", str(store), "--out", str(out), *_overrides(tiny_overrides)])
    assert rc in (0, None)
    assert "Traceback" not in capsys.readouterr().err
    table = json.loads((out / "ablation.json").read_text())
    assert list(table) == ["full", "no-refiner"]
    md = (out / "ablation.md").read_text()
    assert md.count("\n| ") == 3  # header + two rows
    assert "| best refined | s / frame |" in md
    with open(out / "ablation.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["variant"] for r in rows] == ["full", "no-refiner"]
    # the tiny object's frames may all be "object not found": no time then, and the cell says so
    assert all(r["median_s_init_refine"] == "" or float(r["median_s_init_refine"]) > 0 for r in rows)
    assert all(0 <= float(r["refined_best_avg"]) <= 100 for r in rows)
    # no-refiner answers with the initial pose, which is the full row's initial pose
    nr, full = table["no-refiner"]["average"], table["full"]["average"]
    assert nr["refined/adds_0.1d"] == nr["init/adds_0.1d"] == full["init/adds_0.1d"]
    records = [p for p in (store / "box").iterdir() if not p.name.startswith(".")]
    assert len(records) == 1, records


def test_ablation_pose_seconds_is_init_plus_refine():
    from pgpose.eval.ablation import pose_seconds

    rows = [{"timings": {"init": 0.5, "refine": 2.0}}, {"timings": {"init": 0.3}},
            {"timings": {"init": 0.4, "refine": 1.0}}, {"timings": {"segmentation": 0.1}}]
    assert pose_seconds(rows) == 1.4  # median of 2.5, 0.3, 1.4; the frame without an initialiser left out
    assert pose_seconds([{"timings": {"segmentation": 0.1}}, {}]) is None


def test_eval_and_ablate_take_full_frames(tiny_object, tiny_overrides, tmp_path, capsys):
    store = str(tmp_path / "store")
    rc = main(["eval", "--data", str(tiny_object.parent), "--profile", "quick", "--store", store, "--images", "ful",
               "--out", str(tmp_path / "x"), "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "'ful' unknown" in err and "Traceback" not in err
    rc = main(["eval", "--data", str(tiny_object.parent), "--profile", "quick", "--store", store, "--images", "full",
               "--query-masks", "dataset", "--out", str(tmp_path / "x"), "--workers", "1"])
    assert rc == 2 and "masks are of the crops" in capsys.readouterr().err
    out = tmp_path / "ablate"
    rc = main(["ablate", "--data", str(tiny_object.parent), "--variant", "full", "--profile", "quick", "--store", store,
               "--images", "full", "--out", str(out), "--workers", "1", *_overrides(tiny_overrides)])
    assert rc in (0, None)
    assert "full camera frames" in capsys.readouterr().out
    res = json.loads((out / "full" / "results.json").read_text())
    assert res["settings"]["images"] == "full" and all("color_full" in r["image"] for r in res["frames"])
