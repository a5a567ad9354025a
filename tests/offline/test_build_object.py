from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pgpose.build import (
    PROFILES,
    apply_profile,
    build_object,
    fit_key,
    matching_record,
    record_key,
    reusable_fit,
)
from pgpose.data.onepose import read_object
from pgpose.errors import ConfigError
from pgpose.record import RecordStore


def test_build_writes_a_complete_record(tiny_object, tiny_overrides, tmp_path):
    obj = read_object(tiny_object)
    store = RecordStore(tmp_path)
    rec = build_object(obj, "full", store=store, seed=0, profile="quick", overrides=tiny_overrides())
    names = {p.name for p in rec.path.iterdir()}
    assert {"meta.json", "gaussians.ply", "points.ply", "planes.json"} <= names
    meta = json.loads((rec.path / "meta.json").read_text())
    assert meta["variant"]["components"]["representation"] == "pgs"
    assert meta["seed"] == 0 and meta["format_version"] == 1 and "fit" in meta["timings"]
    assert meta["source"] == str(Path(tiny_object).resolve())  # absolute, whatever the working directory
    assert rec.gaussians.num > 0 and len(rec.points) > 0
    # G(0) trained at train_size (40), the planar rounds at planar_train_size (48 <= the 64 px frames)
    assert meta["info"]["fit"]["planar_train_size"] == 48
    # how large the object appears in the reference frames: the median over them (the gate of full frames)
    from pgpose.geometry.camera import image_zoom
    zooms = [image_zoom(f.K, f.image().shape[1::-1]) for f in obj.reference.frames]
    assert meta["info"]["reference_zoom"] == pytest.approx(float(np.median(zooms)))
    # the points lie on the object: inside its (slightly grown) box
    lo, hi = obj.box3d.min(0), obj.box3d.max(0)
    pad = 0.1 * (hi - lo)
    inside = np.all((rec.points.points >= lo - pad) & (rec.points.points <= hi + pad), axis=1)
    assert inside.mean() > 0.95
    # no checkpoints left once committed
    assert not store.checkpoint_dir(obj.name, rec.meta.key).names()


def test_planar_rounds_never_train_above_the_frames_resolution(tiny_object, tiny_overrides, tmp_path):
    obj = read_object(tiny_object)  # 64 px frames
    over = [o for o in tiny_overrides() if not o.startswith("representation.planar_train_size")]
    rec = build_object(obj, "full", store=RecordStore(tmp_path), seed=0, profile="quick",
                       overrides=[*over, "representation.planar_train_size=256"])
    assert rec.meta.info["fit"]["planar_train_size"] == 64


def test_variants_sharing_a_representation_share_the_record(tiny_object):
    a, sa = apply_profile("full", "quick")
    b, sb = apply_profile("no-refiner", "quick")
    c, sc = apply_profile("no-coplanarity", "quick")
    assert record_key(a, sa) == record_key(b, sb)
    assert record_key(a, sa) != record_key(c, sc)
    assert record_key(*apply_profile("full", "default")) != record_key(a, sa)


def test_the_seed_is_part_of_the_record_key(tiny_object, tiny_overrides, tmp_path):
    """`--seed 1` builds its own record instead of returning seed 0's (and `eval --seeds N` repeats
    the build); seed-0 keys are the keys of records built before the seed was in the key."""
    resolved, stage_cfgs = apply_profile("full", "quick")
    k0 = record_key(resolved, stage_cfgs)
    assert record_key(resolved, stage_cfgs, 0) == k0 and record_key(resolved, stage_cfgs, 3) == f"{k0}-s3"
    obj = read_object(tiny_object)
    store = RecordStore(tmp_path)
    a = build_object(obj, "no-planar", store=store, seed=0, profile="quick", overrides=tiny_overrides("no-planar"))
    b = build_object(obj, "no-planar", store=store, seed=1, profile="quick", overrides=tiny_overrides("no-planar"))
    assert (a.meta.seed, b.meta.seed) == (0, 1) and b.meta.key == f"{a.meta.key}-s1"
    assert b.meta.checksums["gaussians.ply"] != a.meta.checksums["gaussians.ply"]
    assert sorted(store.keys(obj.name)) == sorted([a.meta.key, b.meta.key])


def _as_built_before(store, obj_name, key, new_key, drop_repr=(), drop_stage=(), change=None):
    """Move record ``key`` to ``new_key`` and drop config fields from its meta.json, as a record
    built before those fields existed looks (its key hashed the fields of then)."""
    src, dest = store.path_for(obj_name, key), store.path_for(obj_name, new_key)
    src.rename(dest)
    meta = json.loads((dest / "meta.json").read_text())
    meta["key"] = new_key
    for f in drop_repr:
        del meta["variant"]["configs"]["representation"][f]
    for stage, f in drop_stage:
        del meta["info"]["stages"][stage][f]
    for f, v in (change or {}).items():
        meta["variant"]["configs"]["representation"][f] = v
    (dest / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True))


def test_a_record_built_before_a_config_field_existed_is_reused(tiny_object, tiny_overrides, tmp_path, monkeypatch,
                                                                capsys):
    """A field added to a config (its default keeping the behaviour from before it) changes the
    record key, yet the records built before it answer for a build that leaves it at its default:
    no refit, no second record; a build that sets it, another seed, or a stored field of another
    value or one that no longer exists is another build."""
    from pgpose.representations.vanilla import VanillaGS

    obj = read_object(tiny_object)
    store = RecordStore(tmp_path)
    over = tiny_overrides("no-planar")
    a = build_object(obj, "no-planar", store=store, profile="quick", overrides=over)
    resolved, stage_cfgs = apply_profile("no-planar", "quick", over)
    key = record_key(resolved, stage_cfgs)
    assert a.meta.key == key and matching_record(store, obj.name, resolved, stage_cfgs) == key
    stage = sorted(n for n, c in stage_cfgs.items() if c is not None)[0]
    stage_field = sorted(a.meta.info["stages"][stage])[0]
    # as if `hull_vote` and a stage's first field had been added after the record was built
    _as_built_before(store, obj.name, key, "vanilla-0000000000", drop_repr=["hull_vote"],
                     drop_stage=[(stage, stage_field)])

    assert matching_record(store, obj.name, resolved, stage_cfgs) == "vanilla-0000000000"
    assert matching_record(store, obj.name, resolved, stage_cfgs, seed=1) is None
    monkeypatch.setattr(VanillaGS, "fit", lambda *a, **k: pytest.fail("refitted a record that exists"))
    b = build_object(obj, "no-planar", store=store, profile="quick", overrides=over)
    assert b.meta.key == "vanilla-0000000000" and b.meta.checksums == a.meta.checksums
    assert store.keys(obj.name) == ["vanilla-0000000000"]
    from pgpose.cli.main import main

    sets = [a for o in over for a in ("--set", o)]
    assert main(["build", "--data", str(tiny_object), "--store", str(tmp_path), "--profile", "quick",
                 "--variant", "no-planar", *sets]) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "record exists" in err and "vanilla-0000000000" in err and f"today's {key}" in err
    # the new field set away from its default: not the record's build
    r2, s2 = apply_profile("no-planar", "quick", [*over, "representation.hull_vote=0.5"])
    assert matching_record(store, obj.name, r2, s2) is None

    # a stored value that differs from today's, or a field today's configs lack
    _as_built_before(store, obj.name, "vanilla-0000000000", "vanilla-0000000001",
                     change={"train_size": resolved.configs["representation"]["train_size"] + 8})
    assert matching_record(store, obj.name, resolved, stage_cfgs) is None
    _as_built_before(store, obj.name, "vanilla-0000000001", "vanilla-0000000002",
                     change={"train_size": resolved.configs["representation"]["train_size"], "gone_field": 1})
    assert matching_record(store, obj.name, resolved, stage_cfgs) is None


def test_profile_and_override_errors():
    with pytest.raises(ConfigError, match="unknown build profile"):
        apply_profile("full", "fastest")
    with pytest.raises(ConfigError, match="has no field"):
        apply_profile("full", "quick", ["points.nonsense=1"])
    assert "quick" in PROFILES and "default" in PROFILES


def test_interrupted_build_resumes_to_the_same_record(tiny_object, tiny_overrides, tmp_path, monkeypatch):
    from pgpose.representations import trainer as trainer_mod

    obj = read_object(tiny_object)
    over = tiny_overrides("no-planar")
    ref = build_object(obj, "no-planar", store=RecordStore(tmp_path / "a"), seed=1, profile="quick", overrides=over)

    store = RecordStore(tmp_path / "b")
    real_step = trainer_mod.GaussianTrainer.step
    calls = {"n": 0}

    def flaky_step(self):
        calls["n"] += 1
        if calls["n"] == 13:  # after the checkpoint at step 8
            raise KeyboardInterrupt
        return real_step(self)

    monkeypatch.setattr(trainer_mod.GaussianTrainer, "step", flaky_step)
    with pytest.raises(KeyboardInterrupt):
        build_object(obj, "no-planar", store=store, seed=1, profile="quick", overrides=over)
    key = ref.meta.key
    assert not store.exists(obj.name, key)  # no half-written record
    assert "vanilla" in store.checkpoint_dir(obj.name, key).names()
    monkeypatch.setattr(trainer_mod.GaussianTrainer, "step", real_step)
    again = build_object(obj, "no-planar", store=store, seed=1, profile="quick", overrides=over)
    g0, g1 = ref.gaussians, again.gaussians
    assert g0.num == g1.num
    assert np.allclose(g0.means.numpy(), g1.means.numpy(), atol=1e-6)


def test_same_seed_gives_the_same_record(tiny_object, tiny_overrides, tmp_path):
    """Every file of the record (Gaussians, planes, points, templates, network weights) is the same
    for the same data and seed, whatever the global RNG state and torch's thread count."""
    import torch

    obj = read_object(tiny_object)
    a = build_object(obj, "full", store=RecordStore(tmp_path / "a"), seed=2, profile="quick", overrides=tiny_overrides())
    threads = torch.get_num_threads()
    torch.rand(7), np.random.rand(3)  # disturb the global generators
    torch.set_num_threads(1)
    try:
        b = build_object(obj, "full", store=RecordStore(tmp_path / "b"), seed=2, profile="quick",
                         overrides=tiny_overrides())
    finally:
        torch.set_num_threads(threads)
    timing = {"seconds", "bank_seconds", "loop_seconds", "iterations_per_second"}
    for name, digest in a.meta.checksums.items():
        if name == "corrnet.json":  # training statistics: equal but for the timings
            ja, jb = (json.loads((r.path / name).read_text()) for r in (a, b))
            assert {k: v for k, v in ja.items() if k not in timing} == {k: v for k, v in jb.items() if k not in timing}
        else:
            assert b.meta.checksums[name] == digest, name
    assert "corrnet.pt" in a.meta.checksums and "gaussians.ply" in a.meta.checksums


def test_a_stage_change_reuses_the_fit_of_a_record_with_the_same_fit_key(tiny_object, tiny_overrides, tmp_path,
                                                                         monkeypatch):
    """Changing only a build stage's config makes a new record whose Gaussians and planes come
    from the store's record with the same fit key, the same ones a fresh fit gives; another seed
    or representation has another fit key, and force fits again."""
    from pgpose.representations.pgs import PlanarGS

    obj = read_object(tiny_object)
    store = RecordStore(tmp_path / "s")
    over = tiny_overrides()
    a = build_object(obj, "full", store=store, seed=0, profile="quick", overrides=over)
    stage_change = [*over, "corrnet.iterations=3"]
    fresh = build_object(obj, "full", store=RecordStore(tmp_path / "fresh"), seed=0, profile="quick",
                         overrides=stage_change)
    assert fresh.meta.info["fit_reused_from"] is None

    fits = {"n": 0}
    real_fit = PlanarGS.fit

    def counting_fit(self, *args, **kwargs):
        fits["n"] += 1
        return real_fit(self, *args, **kwargs)

    monkeypatch.setattr(PlanarGS, "fit", counting_fit)
    b = build_object(obj, "full", store=store, seed=0, profile="quick", overrides=stage_change)
    assert fits["n"] == 0 and b.meta.key != a.meta.key
    assert b.meta.info["fit_reused_from"] == a.meta.key and b.meta.info["fit_key"] == a.meta.info["fit_key"]
    for name in ("gaussians.ply", "planes.json", "points.ply"):
        assert b.meta.checksums[name] == a.meta.checksums[name] == fresh.meta.checksums[name], name
    assert b.meta.checksums["corrnet.pt"] != a.meta.checksums["corrnet.pt"]
    assert b.meta.info["fit"] == a.meta.info["fit"]

    resolved = apply_profile("full", "quick", stage_change)[0]
    assert reusable_fit(store, obj.name, fit_key(obj, resolved, 0)) == b.meta.key  # the most recent lender
    assert reusable_fit(store, obj.name, fit_key(obj, resolved, 1)) is None  # another seed: no lender
    no_coplanarity = apply_profile("no-coplanarity", "quick", stage_change)[0]
    assert fit_key(obj, no_coplanarity, 0) != fit_key(obj, resolved, 0)
    again = build_object(obj, "full", store=store, seed=0, profile="quick", overrides=stage_change, force=True)
    assert fits["n"] == 1 and again.meta.info["fit_reused_from"] is None


def test_a_record_is_not_reused_for_other_reference_data_of_the_same_name(tiny_object, tiny_overrides, tmp_path):
    """Every synthetic root has its `box`: the record key hashes configs, so the record found
    under it must also have been built from these reference frames (a moved folder still is)."""
    import shutil

    from pgpose.data.synth import generate
    from pgpose.errors import DataError

    store = RecordStore(tmp_path / "s")
    a = build_object(read_object(tiny_object), "no-planar", store=store, profile="quick",
                     overrides=tiny_overrides("no-planar"))
    moved = shutil.copytree(tiny_object, tmp_path / "moved" / tiny_object.name)
    assert build_object(read_object(moved), "no-planar", store=store, profile="quick",
                        overrides=tiny_overrides("no-planar")).meta.checksums == a.meta.checksums
    other = generate(tmp_path / "other", 1, seed=4, frames_ref=10, frames_test=1, size=64, shapes=["box"],
                     progress=False, workers=1)[0]
    obj = read_object(other)
    assert obj.name == read_object(tiny_object).name
    with pytest.raises(DataError, match="built from other reference data"):
        build_object(obj, "no-planar", store=store, profile="quick", overrides=tiny_overrides("no-planar"))
    b = build_object(obj, "no-planar", store=store, profile="quick", overrides=tiny_overrides("no-planar"), force=True)
    assert b.meta.info["reference_digest"] != a.meta.info["reference_digest"]


def test_force_drops_the_checkpoints_of_an_interrupted_build(tiny_object, tiny_overrides, tmp_path):
    """`--force` fits again (after images changed in place, say): it does not resume."""
    obj = read_object(tiny_object)
    store = RecordStore(tmp_path)
    resolved, stage_cfgs = apply_profile("no-planar", "quick", tiny_overrides("no-planar"))
    key = record_key(resolved, stage_cfgs)
    ck = store.checkpoint_dir(obj.name, key)
    ck.save_checkpoint("fit", {"not": "a fit"})  # what an earlier, interrupted build might have left
    rec = build_object(obj, "no-planar", store=store, profile="quick", overrides=tiny_overrides("no-planar"),
                       force=True)
    assert rec.gaussians.num > 0 and "fit" in rec.meta.timings and not ck.names()
