"""``pgpose records``: the store's records and unfinished builds listed, and deleted on request."""

from __future__ import annotations

import json

import numpy as np
from pgpose.cli.main import main

from pgpose.record import RecordMeta, RecordStore
from pgpose.representations.gaussians import GaussianModel


def _store(tmp_path) -> RecordStore:
    store = RecordStore(tmp_path / "store")
    g = GaussianModel.from_points(np.random.default_rng(0).normal(size=(20, 3)), sh_degree=0)
    extra = ["representation.coplanarity_weight=0", "corrnet.iterations=50"]  # the variant's own, and one more
    store.write("box", "pgs-aaa", RecordMeta("box", {"name": "no-coplanarity", "overrides": extra}, 0, "/d/box",
                                             None, None, 0.1, info={"profile": "quick"}), g)
    store.write("mug", "pgs-bbb", RecordMeta("mug", {"name": "full"}, 0, "/d/mug", None, None, 0.1), g)
    store.checkpoint_dir("mug", "pgs-ccc").save_checkpoint("fit", {"step": 1})
    return store


def test_records_lists_records_and_interrupted_builds(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    store = _store(tmp_path)
    assert main(["records", "--store", str(store.root)]) == 0
    out = capsys.readouterr().out
    for text in ("pgs-aaa", "no-coplanarity (quick)", "--set corrnet.iterations=50", "pgs-bbb", "full (?)",
                 "unfinished builds", "interrupted", "pgs-ccc", "2 record(s), 1 unfinished build(s)"):
        assert text in out, text
    assert "--set representation.coplanarity_weight=0" not in out  # the named variant's own definition
    assert main(["records", "--store", str(store.root), "--json", "-o", "box"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["key"] for r in doc["records"]] == ["pgs-aaa"] and doc["unfinished"] == []
    assert doc["records"][0]["profile"] == "quick" and doc["records"][0]["size_bytes"] > 0


def test_records_remove(tmp_path, capsys):
    store = _store(tmp_path)
    assert main(["records", "--store", str(store.root), "--remove", "box/pgs-aaa", "--remove", "mug"]) == 0
    err = capsys.readouterr().err
    assert "removed box/pgs-aaa" in err and "removed mug/pgs-bbb" in err and "removed mug/pgs-ccc" in err
    assert store.objects() == [] and store.unfinished() == []
    assert main(["records", "--store", str(store.root)]) == 0
    assert "no records in" in capsys.readouterr().out
    assert main(["records", "--store", str(store.root), "--remove", "cat"]) == 2
    assert "no record of 'cat'" in capsys.readouterr().err
    assert main(["records", "--store", str(store.root), "--remove", "box/"]) == 2
    assert "expected OBJECT or OBJECT/KEY" in capsys.readouterr().err


def test_records_of_a_store_that_is_a_file(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert main(["records", "--store", str(tmp_path / "file")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
