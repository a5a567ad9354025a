"""`pgpose synth` and `pgpose check` through the real CLI entry point."""

from __future__ import annotations

from pathlib import Path

import pytest
from pgpose.cli.main import main

SYNTH = ["--objects", "1", "--frames-ref", "2", "--frames-test", "2", "--size", "48", "--quiet", "--workers", "1"]


@pytest.fixture(scope="module")
def synth_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("cli_synth")
    assert main(["synth", "--out", str(root), "--seed", "4", "--shapes", "bottle", *SYNTH]) == 0
    return root


def test_synth_writes_a_dataset(synth_root: Path, capsys: pytest.CaptureFixture) -> None:
    (obj,) = list(synth_root.iterdir())
    assert obj.name == "0001-bottle-bottle"
    assert len(list((obj / "bottle-1" / "color").glob("*.png"))) == 2
    assert main(["check", str(synth_root)]) == 0
    out = capsys.readouterr().out
    assert "0001-bottle-bottle" in out and "ok: 1 object(s)" in out


def test_check_reports_broken_pose(synth_root: Path, capsys: pytest.CaptureFixture) -> None:
    bad = synth_root / "0001-bottle-bottle" / "bottle-2" / "poses_ba" / "1.txt"
    good = bad.read_text()
    try:
        bad.write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n")
        rc = main(["check", str(synth_root)])
        out = capsys.readouterr()
    finally:
        bad.write_text(good)
    assert rc == 2
    errors = [line for line in out.out.splitlines() if line.startswith("error:")]
    assert errors == [f"error: {bad}: expected a 4x4 matrix, got 3x4"]
    assert "Traceback" not in out.out + out.err


def test_synth_bad_arguments_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["synth", "--out", str(tmp_path), "--shapes", "sphere", *SYNTH]) == 2
    err = capsys.readouterr().err
    assert "unknown shape families ['sphere']" in err and "Traceback" not in err


def test_check_takes_data_as_an_option_and_skips_hidden_folders(synth_root: Path, capsys: pytest.CaptureFixture) -> None:
    hidden = synth_root / ".0002-wedge-doorstop.tmp"
    (hidden / "wedge-1").mkdir(parents=True)  # what an interrupted writer leaves
    (hidden / "box3d_corners.txt").write_text("0 0 0\n")
    try:
        assert main(["check", "--data", str(synth_root)]) == 0
        out = capsys.readouterr().out
    finally:
        import shutil

        shutil.rmtree(hidden)
    assert "ok: 1 object(s)" in out and ".tmp" not in out
    assert main(["check"]) == 2
    assert "DATA or --data" in capsys.readouterr().err


def test_a_failed_synth_leaves_no_half_written_object(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib

    gen = importlib.import_module("pgpose.data.synth.generate")  # the module (the package exports its function)

    def broken(job):
        raise RuntimeError("disk full")

    monkeypatch.setattr(gen, "_render_and_write", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        gen.generate(tmp_path, 1, 0, 2, 2, 48, shapes=["box"], progress=False, workers=1)
    assert list(tmp_path.iterdir()) == []


def test_synth_workers_must_not_be_negative(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["synth", "--out", str(tmp_path), "--workers", "-3", "--objects", "1", "--quiet"]) == 2
    assert "greater than or equal to 0" in capsys.readouterr().err
