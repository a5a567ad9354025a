"""Tests of the record store: root resolution, keys, latest record, checkpoints."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from pgpose.errors import RecordError
from pgpose.record import RecordMeta, RecordStore, resolve_root
from pgpose.representations.gaussians import GaussianModel


def meta() -> RecordMeta:
    return RecordMeta("x", {"name": "full"}, 0, "/data", None, None, 0.1)


def gauss() -> GaussianModel:
    return GaussianModel.from_points(np.random.default_rng(0).normal(size=(20, 3)), sh_degree=0)


def test_root_resolution_order(tmp_path, monkeypatch):
    monkeypatch.setenv("PGPOSE_STORE", str(tmp_path / "env"))
    assert resolve_root(tmp_path / "arg") == tmp_path / "arg"
    assert resolve_root() == tmp_path / "env"
    assert RecordStore().root == tmp_path / "env"
    monkeypatch.delenv("PGPOSE_STORE")
    import platformdirs

    assert resolve_root() == Path(platformdirs.user_cache_dir("pgpose")) / "records"


def test_write_load_latest_and_errors(tmp_path):
    store = RecordStore(tmp_path)
    assert store.list() == [] and store.objects() == []
    store.write("cube", "aaa111", meta(), gauss())
    store.write("cube", "bbb222", meta(), gauss())
    store.write("cat", "aaa111", meta(), gauss())
    assert store.exists("cube", "aaa111") and not store.exists("cube", "ccc")
    assert store.path_for("cube", "aaa111") == tmp_path / "cube" / "aaa111"
    assert [(i.object_name, i.key) for i in store.list()] == [("cat", "aaa111"), ("cube", "aaa111"), ("cube", "bbb222")]
    rec = store.load("cube")
    assert rec.meta.key == "bbb222" and rec.object_name == "cube"
    store.write("cube", "aaa111", meta(), gauss())  # rewrite: now the most recent
    assert store.load("cube").meta.key == "aaa111"
    assert store.load("cube", "bbb222").meta.key == "bbb222"
    with pytest.raises(RecordError, match="known objects: cat, cube"):
        store.load("dog")
    with pytest.raises(RecordError, match="keys: aaa111, bbb222"):
        store.load("cube", "zzz")
    with pytest.raises(RecordError, match="invalid object name"):
        store.path_for("../evil", "k")
    store.remove("cube", "aaa111")
    assert store.keys("cube") == ["bbb222"]


def test_checkpoints(tmp_path):
    store = RecordStore(tmp_path)
    ck = store.checkpoint_dir("cube", "k1")
    assert ck.names() == []
    with pytest.raises(RecordError, match="no checkpoint 'stage1'"):
        ck.load_checkpoint("stage1")
    ck.save_checkpoint("stage1", {"means": torch.ones(3), "step": 7})
    ck.save_checkpoint("stage1", {"means": torch.zeros(3), "step": 8})  # atomic overwrite
    state = ck.load_checkpoint("stage1")
    assert state["step"] == 8 and torch.equal(state["means"], torch.zeros(3))
    assert ck.names() == ["stage1"] and ck.has_checkpoint("stage1")
    assert store.objects() == []  # checkpoints are not records
    other = store.checkpoint_dir("cube", "k2")  # another build of the same object, in progress
    other.save_checkpoint("stage1", {"step": 1})
    store.write("cube", "k1", meta(), gauss())
    assert not ck.path.exists() and other.names() == ["stage1"]
    assert store.keys("cube") == ["k1"]
    store.write("cube", "k2", meta(), gauss())
    assert not other.path.parent.exists()  # no empty .checkpoints folder is left behind


def test_the_newest_record_in_a_newer_format_is_reported_not_skipped(tmp_path):
    import json

    from pgpose.errors import NewerFormatError

    store = RecordStore(tmp_path)
    store.write("cube", "old111", meta(), gauss())
    store.write("cube", "new222", meta(), gauss())
    m = store.path_for("cube", "new222") / "meta.json"
    m.write_text(json.dumps({**json.loads(m.read_text()), "format_version": 99}))
    with pytest.raises(NewerFormatError, match="upgrade pgpose"):
        store.load("cube")  # not the older record as if it were the newest
    assert store.load("cube", "old111").meta.key == "old111"


def test_a_second_build_of_the_same_record_is_refused_while_the_first_runs(tmp_path):
    import subprocess
    import sys
    import time

    store = RecordStore(tmp_path)
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time\n"
        "from pgpose.record import RecordStore\n"
        f"with RecordStore({str(tmp_path)!r}).build_lock('cube', 'aaa111'):\n"
        "    print('held', flush=True)\n"
        "    time.sleep(30)\n")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RecordError, match=rf"another build of this record is running \(pid {holder.pid}\)"):
            with store.build_lock("cube", "aaa111"):
                pass
        with store.build_lock("cube", "bbb222"):  # another record: free
            pass
        assert store.build_holder("cube", "aaa111") == holder.pid and store.build_holder("cube", "bbb222") is None
    finally:
        holder.kill()
        holder.wait()
    assert store.build_holder("cube", "aaa111") is None  # its pid is left in the file, and is no process
    t0 = time.monotonic()
    with store.build_lock("cube", "aaa111"):  # the holder died: the lock went with it
        assert time.monotonic() - t0 < 5


def test_list_unfinished_and_delete(tmp_path):
    store = RecordStore(tmp_path)
    m = RecordMeta("x", {"name": "no-coplanarity", "overrides": ["representation.coplanarity_weight=0"]}, 1,
                   "/data/cube", None, None, 0.1, info={"profile": "quick", "reference_frames": 40})
    store.write("cube", "aaa111", m, gauss())
    store.write("cube", "bbb222", meta(), gauss())
    store.write("cat", "aaa111", meta(), gauss())
    store.checkpoint_dir("cube", "ccc333").save_checkpoint("fit", {"step": 3})  # a build cut off
    info = {(r.object_name, r.key): r for r in store.list()}
    r = info["cube", "aaa111"]
    assert (r.variant, r.overrides, r.profile, r.seed, r.source, r.reference_frames) == (
        "no-coplanarity", ["representation.coplanarity_weight=0"], "quick", 1, "/data/cube", 40)
    assert r.size_bytes > 0 and r.error is None
    [b] = store.unfinished()
    assert (b.object_name, b.key, b.stages, b.running_pid) == ("cube", "ccc333", ["fit"], None) and b.size_bytes > 0
    with store.build_lock("cube", "ccc333"):  # the same build, running again
        assert store.unfinished()[0].running_pid == os.getpid()
    with store.build_lock("cube", "bbb222"), pytest.raises(RecordError, match="nothing was removed"):
        store.delete("cube")  # a build running into one of them: none is deleted
    assert store.keys("cube") == ["aaa111", "bbb222"] and len(store.unfinished()) == 1
    assert store.delete("cube", "aaa111") == ["aaa111"]
    assert store.keys("cube") == ["bbb222"]
    with pytest.raises(RecordError, match="its records: bbb222, ccc333"):
        store.delete("cube", "zzz999")
    with pytest.raises(RecordError, match="objects: cat, cube"):
        store.delete("dog")
    assert store.delete("cube") == ["bbb222", "ccc333"]  # the interrupted build too
    assert store.objects() == ["cat"] and store.unfinished() == []


def test_odd_metas_and_a_store_that_is_a_file(tmp_path):
    import json

    store = RecordStore(tmp_path / "store")
    store.write("cube", "aaa111", meta(), gauss())
    store.write("cube", "bbb222", meta(), gauss())
    m = store.path_for("cube", "bbb222") / "meta.json"
    m.write_text(json.dumps({**json.loads(m.read_text()), "variant": {"name": "full", "overrides": None},
                             "info": {"reference_frames": "many"}}))
    info = {r.key: r for r in store.list()}
    assert info["aaa111"].error is None and "unexpected content" in info["bbb222"].error
    (tmp_path / "file").write_text("")
    with pytest.raises(RecordError, match="is a file, not a folder"):
        RecordStore(tmp_path / "file").list()
    with pytest.raises(RecordError, match="is a file, not a folder"):
        RecordStore(tmp_path / "file").delete("cube")
