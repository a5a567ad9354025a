"""`pgpose build` through the real CLI entry point, on a tiny synthetic object."""

from __future__ import annotations

import shutil

from pgpose.cli.main import main
from pgpose.cli.render import write_renders

from pgpose.data.onepose import read_object
from pgpose.record import RecordStore


def test_build_then_reuse_and_warn_on_a_capped_network(tiny_object, tiny_overrides, tmp_path, capsys):
    def _sets(*extra: str) -> list[str]:
        return [a for o in (*tiny_overrides(), *extra) for a in ("--set", o)]

    store = str(tmp_path / "store")
    assert main(["build", "--data", str(tiny_object), "--store", store, "--profile", "quick", *_sets()]) == 0
    err = capsys.readouterr().err
    assert "record" in err and "total" in err and "warning" not in err
    assert main(["build", "--data", str(tiny_object), "--store", store, "--profile", "quick", *_sets()]) == 0
    assert "record exists" in capsys.readouterr().err
    # a damaged record is not reported as existing: its problem, and --force
    rec = RecordStore(store).load(read_object(tiny_object).name)
    (rec.path / "points.ply").write_bytes(b"damaged")
    assert main(["build", "--data", str(tiny_object), "--store", store, "--profile", "quick", *_sets()]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert "points.ply" in err and "--force" in err and "record exists" not in err
    assert main(["build", "--data", str(tiny_object), "--store", store, "--profile", "quick", "--force", *_sets()]) == 0
    capsys.readouterr()
    # a training loop that hits its wall-clock cap says so: the weights then depend on the machine
    capped = _sets("corrnet.iterations=50", "corrnet.max_seconds=1e-9")
    assert main(["build", "--data", str(tiny_object), "--store", store, "--profile", "quick", *capped]) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "warning" in err and "corrnet.max_seconds" in err and "of 50 steps" in err
    assert "correspondence network: 1 (" in err  # how many networks, in which precision
    assert "fit reused from record" in err  # only a stage changed: the first record's Gaussians


def test_render_writes_a_contact_sheet_and_finds_moved_data(tiny_object, tiny_overrides, tmp_path, capsys):
    data = tmp_path / "data" / tiny_object.name
    shutil.copytree(tiny_object, data)  # a copy of its own, to move below
    store = str(tmp_path / "store")
    sets = [a for o in tiny_overrides() for a in ("--set", o)]
    assert main(["build", "--data", str(data), "--store", store, "--profile", "quick", *sets]) == 0
    args = ["render", "--object", read_object(data).name, "--store", store, "--views", "2", "--size", "48"]
    assert main([*args, "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "contact_sheet.png").is_file() and len(list((tmp_path / "r").glob("*_depth.png"))) == 2
    capsys.readouterr()
    # the data moved: a clear error naming the record, then --data points at the new place
    (tmp_path / "moved").mkdir()
    moved = data.rename(tmp_path / "moved" / data.name)
    assert main([*args, "--out", str(tmp_path / "r2")]) != 0
    assert "pass --data" in " ".join(capsys.readouterr().err.split())
    assert main([*args, "--out", str(tmp_path / "r2"), "--data", str(moved)]) == 0
    # the demo calls the renderer as a plain function, without typer filling in the options
    rec = RecordStore(store).load(read_object(moved).name)
    sheet = write_renders(rec, tmp_path / "r3", views=2, size=48, data=moved)
    assert sheet.is_file() and len(list((tmp_path / "r3").glob("*_normal.png"))) == 2


def test_build_bad_override_is_a_clear_error(tiny_object, tmp_path, capsys):
    rc = main(["build", "--data", str(tiny_object), "--store", str(tmp_path), "--profile", "quick",
               "--set", "corrnet.nonsense=1"])
    assert rc == 2 and "nonsense" in capsys.readouterr().err
