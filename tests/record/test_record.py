"""Tests of object-record writing, loading and validation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

import pgpose.record.record as record_mod
from pgpose.errors import RecordError
from pgpose.record import FORMAT_VERSION, RecordMeta, load_record, write_record
from pgpose.record.atomic import atomic_dir, clean_stale
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.planes import detect_planes
from pgpose.representations.pointcloud import PointCloud


def make_meta(name: str = "cube") -> RecordMeta:
    return RecordMeta(
        object_name=name, variant={"name": "full", "components": {"representation": "pgs"}}, seed=3,
        source="/data/0801-cube-box", intrinsics=np.array([[100.0, 0, 32], [0, 100, 24], [0, 0, 1]]),
        box3d=np.arange(24, dtype=float).reshape(8, 3) / 100, diameter=0.2, symmetric=True, timings={"train": 1.5},
    )


@pytest.fixture
def parts():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.05, 0.05, (400, 3))
    pts[:200, 2] = 0.05
    gauss = GaussianModel.from_points(pts, rng.uniform(0, 1, (400, 3)), sh_degree=1)
    cloud = PointCloud(pts, np.tile([0, 0, 1.0], (400, 1)))
    planes = detect_planes(pts[:200], cfg=None)
    return gauss, cloud, planes


def test_roundtrip(tmp_path, parts):
    gauss, cloud, planes = parts
    extras = {
        "templates.npz": {"rgb": np.zeros((2, 4, 4, 3), np.uint8), "depth": torch.ones(2, 4, 4)},
        "net.pt": {"w": torch.arange(3.0)},
        "notes.json": {"a": 1},
        "sub/raw.bin": b"\x00\x01",
    }
    rec = write_record(tmp_path / "rec", make_meta(), gauss, cloud, planes, extras)
    loaded = load_record(rec.path)
    m = loaded.meta
    assert m.format_version == FORMAT_VERSION and m.seed == 3 and m.symmetric and m.diameter == 0.2
    assert np.allclose(m.intrinsics, make_meta().intrinsics) and m.box3d.shape == (8, 3)
    assert m.timings == {"train": 1.5} and m.created and m.pgpose_version
    assert set(m.checksums) == {"gaussians.ply", "points.ply", "planes.json", "templates.npz", "net.pt",
                                "notes.json", "sub/raw.bin"}
    for name, t in gauss.tensors().items():
        assert torch.equal(getattr(loaded.gaussians, name), t)
    assert np.array_equal(loaded.points.points, cloud.points)
    assert np.allclose(loaded.planes.normals, planes.normals)
    assert loaded.extra_names() == ["net.pt", "notes.json", "sub", "templates.npz"]
    assert torch.equal(loaded.extra("net.pt")["w"], torch.arange(3.0))
    assert np.array_equal(loaded.extra("templates.npz")["depth"], np.ones((2, 4, 4), np.float32))
    assert loaded.extra("notes.json") == {"a": 1}
    assert (loaded.extra_path("sub") / "raw.bin").read_bytes() == b"\x00\x01"
    with pytest.raises(RecordError, match="no extra 'nope'"):
        loaded.extra("nope")


def test_optional_parts(tmp_path, parts):
    rec = load_record(write_record(tmp_path / "r", make_meta(), parts[0]).path)
    assert rec.points is None and rec.planes is None and rec.extra_names() == []


def test_crash_mid_write_leaves_nothing(tmp_path, parts, monkeypatch):
    gauss, cloud, planes = parts

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(record_mod, "write_points_ply", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        write_record(tmp_path / "rec", make_meta(), gauss, cloud, planes)
    assert list(tmp_path.iterdir()) == []
    # An unstorable extra also aborts cleanly, and an existing record survives a failed rewrite.
    monkeypatch.undo()
    write_record(tmp_path / "rec", make_meta(), gauss)
    with pytest.raises(RecordError, match="cannot store"):
        write_record(tmp_path / "rec", make_meta(), gauss, cloud, extras={"x.bin": object()})
    assert [p.name for p in tmp_path.iterdir()] == ["rec"]
    assert load_record(tmp_path / "rec").points is None


def test_stale_temp_dirs_are_cleaned(tmp_path):
    stale = tmp_path / ".rec.tmp-999999999-abcd"  # no such pid
    stale.mkdir()
    (stale / "gaussians.ply").write_bytes(b"partial")
    aside = tmp_path / ".rec2.old-999999999-abcd"  # crash between the two renames of a replace
    aside.mkdir()
    removed = clean_stale(tmp_path)
    assert set(removed) == {stale, aside}
    assert not stale.exists() and (tmp_path / "rec2").is_dir()
    with atomic_dir(tmp_path / "live") as tmp:
        assert clean_stale(tmp_path) == []  # our own pid is alive
        (tmp / "f").write_text("x")
    assert (tmp_path / "live" / "f").read_text() == "x"


def test_corrupt_file_detected(tmp_path, parts):
    rec = write_record(tmp_path / "rec", make_meta(), *parts)
    f = rec.path / "points.ply"
    data = bytearray(f.read_bytes())
    data[-1] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(RecordError, match=r"points\.ply.*checksum mismatch"):
        load_record(rec.path)
    load_record(rec.path, verify=False)  # opening without verification still works
    (rec.path / "planes.json").unlink()
    with pytest.raises(RecordError, match="missing"):
        load_record(rec.path)


def test_meta_validation(tmp_path, parts):
    rec = write_record(tmp_path / "rec", make_meta(), parts[0])
    meta_path = rec.path / "meta.json"
    data = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**data, "format_version": 2}))
    with pytest.raises(RecordError, match=r"record format 2 is newer than this pgpose supports \(1\); upgrade pgpose"):
        load_record(rec.path)
    del data["diameter"]
    meta_path.write_text(json.dumps(data))
    with pytest.raises(RecordError, match="diameter"):
        load_record(rec.path)
    meta_path.write_text("{not json")
    with pytest.raises(RecordError, match="JSON"):
        load_record(rec.path)
    meta_path.unlink()
    with pytest.raises(RecordError, match="no meta.json"):
        load_record(rec.path)
    with pytest.raises(RecordError, match="not found"):
        load_record(tmp_path / "missing")


def test_bad_extra_names(tmp_path, parts):
    for name in ["../x.json", "meta.json", ".hidden", ""]:
        with pytest.raises(RecordError):
            write_record(tmp_path / "rec", make_meta(), parts[0], extras={name: {}})
    assert not (tmp_path / "rec").exists()


@pytest.mark.parametrize("field, value, words", [
    ("variant", None, "'variant' must be dict"),
    ("checksums", None, "'checksums' must be dict"),
    ("created", None, "'created' must be str"),
    ("symmetric", "false", "'symmetric' must be bool"),
    ("seed", True, "'seed' must be int"),
    ("format_version", True, "non-integer field 'format_version'"),
    ("diameter", "0.2", "'diameter' must be int or float"),
])
def test_meta_fields_of_the_wrong_type_are_named(tmp_path, parts, field, value, words):
    rec = write_record(tmp_path / "rec", make_meta(), parts[0])
    meta_path = rec.path / "meta.json"
    meta_path.write_text(json.dumps({**json.loads(meta_path.read_text()), field: value}))
    with pytest.raises(RecordError, match=words):
        load_record(rec.path)


def test_atomic_files_get_the_umask_permissions(tmp_path):
    import os
    import stat

    from pgpose.record.atomic import atomic_write_text

    p = atomic_write_text(tmp_path / "results.json", "{}")
    plain = tmp_path / "plain.txt"
    plain.write_text("{}")
    assert stat.S_IMODE(os.stat(p).st_mode) == stat.S_IMODE(os.stat(plain).st_mode)


def test_a_failed_final_rename_puts_the_old_record_back(tmp_path, monkeypatch):
    import os

    dest = tmp_path / "rec"
    dest.mkdir()
    (dest / "old.txt").write_text("old")
    real_replace = os.replace

    def failing(src, dst):
        if ".tmp-" in Path(src).name and Path(dst) == dest:
            raise OSError(28, "No space left on device")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises(OSError, match="No space"):
        with atomic_dir(dest) as tmp:
            (tmp / "new.txt").write_text("new")
    monkeypatch.setattr(os, "replace", real_replace)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec"] and (dest / "old.txt").read_text() == "old"
