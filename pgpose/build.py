"""``build_object``: the offline stage, from a reference sequence to an object record.

Stages, each resumable (its result is checkpointed in the store until the record is committed):

1. ``segment``: masks of the reference frames (the variant's ``segmenter``);
2. ``fit``: the variant's ``representation`` (vanilla 3DGS or planar GS) on the masked views;
3. ``points``: the dense point cloud, back-projected planar depth (paper Eq. 2);
4. the registered *build stages* (:func:`build_stage`), e.g. RGB-D templates and the per-object
   correspondence network, each adding files to the record;
5. the record is written atomically to the store (:class:`pgpose.record.RecordStore`).

Records are keyed by the object name, a hash of everything that shapes them (the
representation and segmenter configs, the build profile and the stage configs) and the seed, so
variants that share a representation reuse one record. A record whose stage configs differ (say
``--set corrnet.iterations=2000``) is a new record, but its fit is taken from a record in the
store that has the same *fit key* (:func:`fit_key`: representation and segmenter configs, seed,
reference data and pgpose version), so tuning a stage does not fit the Gaussians again. A record
built before a config field existed answers for a build that leaves the field at its default
(:func:`matching_record`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pgpose import config as _config
from pgpose import registry
from pgpose.config import cfg_field
from pgpose.errors import ConfigError, DataError, PgposeError, RecordError
from pgpose.geometry.camera import image_zoom
from pgpose.record import Checkpoints, ObjectRecord, RecordMeta, RecordStore
from pgpose.record.record import pgpose_version, read_meta
from pgpose.representations.base import Progress
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.planes import PlaneSet
from pgpose.representations.pointcloud import PointCloud
from pgpose.representations.render_cloud import render_cloud
from pgpose.representations.views import TrainView, make_views
from pgpose.types import Frame, ObjectData
from pgpose.variants import SLOTS, ResolvedVariant, resolve

#: Variant slots the offline build needs.
BUILD_SLOTS = ("representation", "segmenter", "rasterizer")

#: Build profiles: overrides applied to the variant (``slot.field=value``) and to build stages
#: (``stage.field=value``). Fields a component does not have are skipped.
PROFILES: dict[str, list[str]] = {
    "quick": [
        "representation.iterations=500",
        "representation.planar_iterations=200",
        "representation.rounds=1",
        "representation.train_size=96",
        "representation.init_points=2500",
        "representation.densify.max_gaussians=15000",
        "points.render_size=128",
        "templates.count=64",
        "corrnet.bank_views=300",
        "corrnet.iterations=800",
        "corrnet.members=1",
        "corrnet.max_seconds=240",
    ],
    "default": [],
}


@dataclass
class PointsConfig:
    """The record's dense point cloud."""

    render_size: int = cfg_field(192, "longer image side of the depth renders that are back-projected")
    max_views: int = cfg_field(40, "reference views rendered (farthest-point keyframes)")
    voxel: float = cfg_field(0.008, "voxel size of the fused cloud, as a fraction of the diameter")
    min_alpha: float = cfg_field(0.8, "pixels with less rendered opacity are not back-projected")
    outlier_std: float = cfg_field(2.0, "statistical outlier removal: drop points beyond mean + this many std")


@dataclass
class BuildContext:
    """What build stages see.

    Attributes:
        obj: the object's data.
        variant: the resolved variant (after profile overrides).
        seed: build seed.
        views: reference views at training resolution, with masks.
        masks: full-resolution reference masks.
        gaussians: the trained Gaussians.
        planes: detected planes (planar GS) or None.
        points: the dense point cloud.
        diameter: object diameter in metres.
        stage_configs: config instance per registered stage.
        progress: progress callback ``(stage, step, total, logs)``.
    """

    obj: ObjectData
    variant: ResolvedVariant
    seed: int
    views: list[TrainView]
    masks: list[np.ndarray]
    gaussians: GaussianModel
    planes: PlaneSet | None
    points: PointCloud
    diameter: float
    stage_configs: dict[str, Any]
    progress: Progress | None = None


@dataclass
class _Stage:
    name: str
    fn: Callable[[BuildContext, Any], dict[str, Any]]
    config: type | None
    order: int


_STAGES: dict[str, _Stage] = {"points": _Stage("points", lambda ctx, cfg: {}, PointsConfig, 0)}


def build_stage(name: str, config: type | None = None, order: int = 100) -> Callable:
    """Register ``fn(ctx: BuildContext, cfg) -> {record file name: value}`` as a build stage.

    Stages run in ``order`` after the point cloud; what they return is written into the record
    (see :func:`pgpose.record.write_record` for the value types).
    """

    def deco(fn: Callable[[BuildContext, Any], dict[str, Any]]) -> Callable:
        if name in _STAGES and _STAGES[name].fn is not fn:
            raise ConfigError(f"build stage {name!r} is already registered")
        _STAGES[name] = _Stage(name, fn, config, order)
        return fn

    return deco


def stages() -> list[str]:
    """Registered build stages in execution order."""
    registry.kinds()  # make sure built-in modules (which register stages) are imported
    return [s.name for s in sorted(_STAGES.values(), key=lambda s: (s.order, s.name))]


def apply_profile(variant: str, profile: str, overrides: list[str] | tuple[str, ...] = ()) -> tuple[ResolvedVariant, dict[str, Any]]:
    """Resolve a variant string with a build profile's overrides, plus the build-stage configs.

    Overrides whose head is a build stage (``points.voxel=0.003``) configure that stage; the
    others go to the variant (``representation.iterations=100``). A profile override of a field
    the chosen component does not have is skipped (profiles serve every representation); a user
    override of an unknown field is an error.

    Raises:
        ConfigError: unknown profile, stage field or variant field.
    """
    if profile not in PROFILES:
        raise ConfigError(f"unknown build profile {profile!r}; known profiles: {sorted(PROFILES)}")
    names = stages()
    base = resolve(variant, require=BUILD_SLOTS)
    var_over: list[str] = []
    stage_over: dict[str, dict[str, Any]] = {n: {} for n in names}
    for ov in [*PROFILES[profile], *overrides]:
        from_profile = ov in PROFILES[profile] and ov not in overrides
        key, value = _config.parse_override(ov)
        head, _, rest = key.partition(".")
        top = rest.split(".")[0]
        if head in stage_over:
            cls = _STAGES[head].config
            known = {f.name for f in dataclasses.fields(cls)} if cls is not None else set()
            if top not in known:
                if from_profile:
                    continue
                raise ConfigError(f"override {ov!r}: build stage {head!r} has no field {top!r}; fields: {sorted(known)}")
            _config.set_dotted(stage_over[head], rest, value)
        elif from_profile and top not in base.configs.get(head, {}):
            continue
        else:
            var_over.append(ov)
    resolved = resolve(variant, var_over, require=BUILD_SLOTS)
    cfgs = {}
    for n in names:
        cls = _STAGES[n].config
        cfgs[n] = _config.from_dict(cls, stage_over[n], where=f"build stage {n!r}") if cls is not None else None
    return resolved, cfgs


def record_key(variant: ResolvedVariant, stage_configs: dict[str, Any], seed: int = 0) -> str:
    """Store key of the record a variant needs: hash of representation, segmenter and stages,
    with ``-s<seed>`` appended for a seed other than 0 (seed-0 keys read as before seeds were
    part of the key).

    Example: ``pgs-ed7f9c5ec5`` (seed 0), ``pgs-ed7f9c5ec5-s1`` (seed 1).
    """
    payload = {
        "repr": variant.slot_key("representation", "segmenter"),
        "stages": {k: (_config.to_dict(v) if v is not None else None) for k, v in sorted(stage_configs.items())},
    }
    digest = hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:10]
    suffix = f"-s{int(seed)}" if seed else ""
    return f"{variant.components['representation']}-{digest}{suffix}"


def matching_record(store: RecordStore, object_name: str, variant: ResolvedVariant,
                    stage_configs: dict[str, Any], seed: int = 0) -> str | None:
    """Key of the committed record of ``object_name`` that a build of ``variant`` with
    ``stage_configs`` and ``seed`` would make, or None.

    The record under :func:`record_key` where there is one; else the newest record built the
    same way before some of today's config fields existed: same seed, same representation and
    segmenter components, and the same representation, segmenter and stage configs once the
    fields its ``meta.json`` lacks are taken at their defaults. A field added to a config keeps
    the behaviour from before it at its default (the project's rule for new options), so adding
    one does not make every store rebuild. Records that cannot be read are skipped.
    """
    key = record_key(variant, stage_configs, seed)
    if store.exists(object_name, key):
        return key
    found: list[tuple[str, str]] = []
    for other in store.keys(object_name):
        try:
            meta = read_meta(store.path_for(object_name, other))
        except RecordError:
            continue
        if int(meta.seed) == int(seed) and _same_build(meta, variant, stage_configs):
            found.append((meta.created, other))
    return max(found)[1] if found else None


def _same_build(meta: RecordMeta, variant: ResolvedVariant, stage_configs: dict[str, Any]) -> bool:
    """Whether ``meta`` records a build of ``variant``'s representation and segmenter with
    ``stage_configs``, its missing config fields taken at their defaults (see :func:`matching_record`)."""
    built = meta.variant if isinstance(meta.variant, dict) else {}
    comps, cfgs = built.get("components") or {}, built.get("configs") or {}
    stored_stages = (meta.info or {}).get("stages")
    if not isinstance(stored_stages, dict) or set(stored_stages) != set(stage_configs):
        return False
    try:
        for slot in ("representation", "segmenter"):
            if comps.get(slot) != variant.components[slot]:
                return False
            cfg = registry.make_config(SLOTS[slot], variant.components[slot], cfgs.get(slot) or {})
            if (_config.to_dict(cfg) if cfg is not None else {}) != variant.configs[slot]:
                return False
        for name, cfg in stage_configs.items():
            theirs = stored_stages[name]
            if cfg is None or theirs is None:
                if cfg is not theirs:
                    return False
            elif _config.to_dict(_config.from_dict(type(cfg), theirs)) != _config.to_dict(cfg):
                return False
    except (PgposeError, TypeError):
        return False  # a field that no longer exists, a value of another type: another build
    return True


def fit_key(obj: ObjectData, variant: ResolvedVariant, seed: int) -> str:
    """Hash of everything the fit depends on: the representation and segmenter configs, the
    seed, the reference data (folder, frame count, poses and intrinsics) and the pgpose version.

    Two builds with the same fit key produce the same Gaussians and planes, so a record with it
    can lend its fit to a build that differs only in its stages (:func:`reusable_fit`). The
    images and masks are not hashed (reading them all again would cost more than the check is
    worth): after changing them in place, under the same folder and poses, build with ``force``.
    """
    payload = {
        "repr": variant.slot_key("representation", "segmenter"),
        "seed": int(seed),
        "source": str(Path(obj.path).resolve()),
        "frames": len(obj.reference.frames),
        "cameras": _camera_digest(obj),
        "version": pgpose_version(),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _camera_digest(obj: ObjectData) -> str:
    frames = obj.reference.frames
    cams = np.concatenate([np.stack([np.asarray(f.T_cam_obj, np.float64).reshape(4, 4) for f in frames]).ravel(),
                           np.stack([np.asarray(f.K, np.float64) for f in frames]).ravel()])
    return hashlib.sha256(np.round(cams, 9).tobytes()).hexdigest()


def reference_digest(obj: ObjectData) -> str:
    """16 hex digits of the reference sequence's frame count, poses and intrinsics (not its folder).

    Stored in ``meta.json`` (``info.reference_digest``) so that a record found under the key a
    build asks for is used only for the reference data it was built from: two datasets may hold
    objects of the same name (every ``pgpose synth`` root has its ``box``), and the record key
    hashes configs, not data. Moving the data to another folder keeps the digest.
    """
    payload = {"frames": len(obj.reference.frames), "cameras": _camera_digest(obj)}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def check_same_reference(record: ObjectRecord, obj: ObjectData, digest: str | None = None) -> None:
    """Raise when ``record`` was built from other reference data than ``obj``'s
    (:func:`reference_digest`; ``digest`` when already computed). Records written before the
    digest was stored pass.

    Raises:
        DataError: the record's reference digest differs (what to do is in the message).
    """
    theirs = record.meta.info.get("reference_digest")
    if theirs is not None and theirs != (digest or reference_digest(obj)):
        raise DataError(
            record.path,
            f"this record of {obj.name!r} was built from other reference data "
            f"({record.meta.source}, {record.meta.info.get('reference_frames', '?')} frames) than {obj.path} "
            f"({len(obj.reference.frames)} frames, other poses or intrinsics); keep each dataset's records apart "
            "with --store DIR, or rebuild this one with --force (pgpose build)")


def reusable_fit(store: RecordStore, object_name: str, fkey: str, exclude: str | None = None) -> str | None:
    """Key of a committed record of ``object_name`` whose fit has the fit key ``fkey`` (the most
    recent one), or None. Records that cannot be read, or that were built before fit keys were
    stored, are skipped."""
    found: list[tuple[str, str]] = []
    for key in store.keys(object_name):
        if key == exclude:
            continue
        try:
            meta = read_meta(store.path_for(object_name, key))
        except RecordError:
            continue
        if meta.info.get("fit_key") == fkey:
            found.append((meta.created, key))
    return max(found)[1] if found else None


def segment_references(obj: ObjectData, variant: ResolvedVariant) -> list[np.ndarray]:
    """(H, W) bool masks of ``obj``'s reference frames by the variant's segmenter, as the build uses them."""
    seg = variant.build("segmenter")
    frames = obj.reference.frames
    if hasattr(seg, "segment_sequence"):
        return [np.asarray(m, bool) for m in seg.segment_sequence(frames, obj.box3d)]
    return [np.asarray(seg.segment(f), bool) for f in frames]


def median_zoom(frames: Sequence[Frame], masks: Sequence[np.ndarray]) -> float:
    """Median over the reference frames of their focal length per pixel of the longer image side
    (:func:`~pgpose.geometry.camera.image_zoom`; each frame's size read off its
    mask): how large the object appears in them, steadier than any one frame's where the crops
    (and their K) vary, as OnePose's do."""
    return float(np.median([image_zoom(f.K, m.shape[1::-1]) for f, m in zip(frames, masks, strict=True)]))


def _views_at(obj: ObjectData, masks: list[np.ndarray], size: int) -> list[TrainView]:
    return make_views(obj.reference.frames, masks, size)


def build_object(
    obj: ObjectData,
    variant: str = "full",
    *,
    store: RecordStore,
    seed: int = 0,
    profile: str = "default",
    overrides: list[str] | tuple[str, ...] = (),
    progress: Progress | None = None,
    force: bool = False,
) -> ObjectRecord:
    """Build (or reuse) the record of ``obj`` for ``variant``.

    Args:
        obj: the object; its reference sequence (``-1``) is used.
        variant: a variant name or composite string.
        store: where records and checkpoints live.
        seed: seed of every stochastic step.
        profile: build profile (:data:`PROFILES`).
        overrides: extra ``slot.field=value`` / ``stage.field=value`` overrides.
        progress: ``(stage, step, total, logs)`` callback.
        force: rebuild even when the record exists, from scratch: the checkpoints of an
            interrupted build are dropped, and the Gaussians are fitted again instead of taken
            from a record with the same fit key (:func:`reusable_fit`).

    Returns:
        The committed record.
    """
    resolved, stage_cfgs = apply_profile(variant, profile, overrides)
    name = obj.name
    key = record_key(resolved, stage_cfgs, seed)
    ref_digest = reference_digest(obj)
    found = None if force else matching_record(store, name, resolved, stage_cfgs, seed)
    if found is not None:
        rec = store.load(name, found)
        check_same_reference(rec, obj, ref_digest)
        return rec
    with store.build_lock(name, key):
        return _build_record(obj, resolved, stage_cfgs, key, ref_digest, store=store, seed=seed, profile=profile,
                             progress=progress, force=force)


def _build_record(obj: ObjectData, resolved: ResolvedVariant, stage_cfgs: dict[str, Any], key: str, ref_digest: str,
                  *, store: RecordStore, seed: int, profile: str, progress: Progress | None,
                  force: bool) -> ObjectRecord:
    """:func:`build_object`'s work once it holds the record's build lock."""
    name = obj.name
    ck: Checkpoints = store.checkpoint_dir(name, key)
    if force:
        ck.clear()  # fit again, as asked: an interrupted build's checkpoints are not reused either
    if ck.has_checkpoint("reference") and ck.load_checkpoint("reference", weights_only=False) != ref_digest:
        ck.clear()  # an interrupted build of another dataset's object of this name: start afresh
    if not ck.has_checkpoint("reference"):
        ck.save_checkpoint("reference", ref_digest)
    timings: dict[str, float] = {}
    torch.manual_seed(seed)

    def timed(stage: str, fn: Callable[[], Any]) -> Any:
        t0 = time.perf_counter()
        out = fn()
        timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0
        return out

    # 1. segmentation
    if ck.has_checkpoint("segment"):
        masks = [m.numpy().astype(bool) for m in ck.load_checkpoint("segment")["masks"]]
    else:
        masks = timed("segment", lambda: segment_references(obj, resolved))
        ck.save_checkpoint("segment", {"masks": [torch.from_numpy(m) for m in masks]})
    if progress:
        progress("segment", 1, 1, {})

    # 2. representation
    rep_cfg = resolved.config("representation")
    # A representation may train parts of its fit at a higher resolution (planar GS: the planar
    # rounds); never above the frames' own, and never below the training resolution.
    view_size = rep_cfg.view_size() if hasattr(rep_cfg, "view_size") else rep_cfg.train_size
    view_size = max(rep_cfg.train_size, min(view_size, max(masks[0].shape)))
    views = _views_at(obj, masks, view_size)
    rep = resolved.build("representation")
    fkey = fit_key(obj, resolved, seed)
    lender = None if force or ck.has_checkpoint("fit") else reusable_fit(store, name, fkey, exclude=key)
    if lender is not None:
        t0 = time.perf_counter()
        src = store.load(name, lender)
        gaussians, planes, fit_stats = src.gaussians, src.planes, dict(src.meta.info.get("fit", {}))
        timings["fit"] = time.perf_counter() - t0  # no checkpoint: a resumed build finds the lender again
        if progress:
            progress("fit", 1, 1, {"reused": lender})
    elif ck.has_checkpoint("fit"):
        st = ck.load_checkpoint("fit", weights_only=False)
        gaussians = GaussianModel(**st["gaussians"])
        planes = PlaneSet.from_json(st["planes"]) if st["planes"] else None
        fit_stats = st["stats"]
        timings.update(st["timings"])
    else:
        fit = timed("fit", lambda: rep.fit(views, obj.box3d, obj.diameter, seed, progress, ck))
        gaussians, planes, fit_stats = fit.gaussians, fit.planes, fit.stats
        ck.save_checkpoint("fit", {
            "gaussians": gaussians.tensors(), "planes": planes.to_json() if planes is not None else None,
            "stats": fit_stats, "timings": dict(timings),
        })

    # 3. point cloud
    pcfg: PointsConfig = stage_cfgs["points"]
    def make_points() -> PointCloud:
        from pgpose.representations.keyframes import fps_views
        pviews = _views_at(obj, masks, pcfg.render_size)
        idx = fps_views(np.stack([v.T_cam_obj.numpy() for v in pviews]), pcfg.max_views)
        return render_cloud(gaussians, [pviews[i] for i in idx], min_alpha=pcfg.min_alpha,
                            voxel=pcfg.voxel * obj.diameter, outlier_std=pcfg.outlier_std, backend="auto")
    points = timed("points", make_points)
    if progress:
        progress("points", 1, 1, {"points": len(points)})

    # 4. registered stages
    ctx = BuildContext(obj, resolved, seed, views, masks, gaussians, planes, points, obj.diameter, stage_cfgs, progress)
    extras: dict[str, Any] = {}
    for sname in stages():
        if sname == "points":
            continue
        st = _STAGES[sname]
        ck_name = f"stage-{sname}"
        if ck.has_checkpoint(ck_name):
            out = ck.load_checkpoint(ck_name, weights_only=False)
            timings[sname] = out.pop("__seconds__", 0.0)
        else:
            t0 = time.perf_counter()
            out = st.fn(ctx, stage_cfgs[sname])
            timings[sname] = time.perf_counter() - t0
            ck.save_checkpoint(ck_name, {**out, "__seconds__": timings[sname]})
        extras.update(out)

    ref = obj.reference.frames[0]
    meta = RecordMeta(
        object_name=name,
        variant=resolved.to_dict(),
        seed=seed,
        source=str(Path(obj.path).resolve()),  # absolute: `pgpose render` reads it from anywhere
        intrinsics=ref.K,
        box3d=obj.box3d,
        diameter=obj.diameter,
        symmetric=obj.symmetric,
        key=key,
        timings=timings,
        info={
            "profile": profile,
            "fit": fit_stats,
            "fit_key": fkey,
            "reference_digest": ref_digest,
            "fit_reused_from": lender,
            "points": len(points),
            "reference_frames": len(obj.reference.frames),
            "image_size": list(ref.image().shape[1::-1]),
            "reference_zoom": median_zoom(obj.reference.frames, masks),
            "stages": {k: (_config.to_dict(v) if v is not None else None) for k, v in stage_cfgs.items()},
        },
    )
    return store.write(name, key, meta, gaussians, points, planes, extras)


__all__ = ["BuildContext", "PROFILES", "PointsConfig", "apply_profile", "build_object", "build_stage", "median_zoom",
           "check_same_reference", "fit_key",
           "matching_record", "record_key", "reference_digest", "reusable_fit", "stages"]
