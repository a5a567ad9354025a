"""`pgpose demo`, the README's main job, end to end through the real CLI entry point (tiny sizes)."""

from __future__ import annotations

import json

from pgpose.cli.main import main


def test_demo_writes_results_overlays_and_renders(tiny_overrides, tmp_path, capsys):
    out = tmp_path / "demo"
    sets = [a for o in tiny_overrides() for a in ("--set", o)]
    rc = main(["demo", "--out", str(out), "--frames-ref", "8", "--frames-test", "2", "--size", "64", "--workers", "1",
               *sets])
    assert rc in (0, None)
    assert "Traceback" not in capsys.readouterr().err
    res = json.loads((out / "results" / "results.json").read_text())
    assert {f["object"] for f in res["frames"]} == {"box", "bottle"}
    for name in ("results.md", "results.csv", "bop.csv", "adds_curve.png"):
        assert (out / "results" / name).is_file(), name
    for obj in ("box", "bottle"):
        assert (out / "renders" / obj / "contact_sheet.png").is_file()
        assert list((out / "results" / "overlays" / obj).glob("*.png"))
