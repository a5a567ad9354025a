"""``evaluate``: build (or reuse) records, estimate every test frame, score and tabulate.

For each object folder under a OnePose-layout root, the record is built from sequence ``-1``
(:func:`pgpose.build.build_object`), every frame of the test sequences is estimated with
:class:`pgpose.pose.PosePipeline`, and the initial and refined poses are scored with ADD(S)
(ADD-S for symmetric objects), 1/3/5 cm-degree and Proj2D; so is the pose closest to the truth
among the initialiser's ranked hypotheses (``init_best``) and among the refined ones
(``refined_best``; the runners-up as they were after the refiner's coarse stages), which says
how much a better choice between the hypotheses could gain. Per-frame results are appended to a
JSON-lines journal in the output folder as they are produced, so an interrupted evaluation
continues where it stopped; with the same seeds the numbers are reproduced exactly. A row is
keyed by the frame and a digest of the run's settings (:func:`run_digest`), so a run with other
settings into the same folder does not take an earlier run's rows for its own.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pgpose.errors import ConfigError, DataError
from pgpose.eval.metrics import pose_errors
from pgpose.eval.workers import FrameJob, FramePool, estimate_frame
from pgpose.record import RecordStore
from pgpose.types import Frame, ObjectData
from pgpose.types import Sequence as Sequence_

#: Metrics aggregated as percentages (booleans per frame).
RATE_KEYS = ("adds_0.1d", "1cm1deg", "3cm3deg", "5cm5deg", "proj2d_5px")
#: Per-frame tags of the pose closest to the truth among the initialiser's hypotheses
#: (``init_best``) and among the refined ones (``refined_best``): the rates a perfect choice
#: between them would reach.
BEST_TAGS = ("init_best", "refined_best")
#: Where the query masks come from: the record's learned segmenter or the test sequences' own.
QUERY_MASKS = ("learned", "dataset")
#: Which images of the test frames are estimated: the object-centred crops (``color/`` with each
#: crop's K) or the full camera frames they were cut from (``color_full/`` with the sequence's
#: ``intrinsics.txt``).
IMAGES = ("crops", "full")


def images_label(images: str) -> str:
    """Suffix of a run's title naming its images: empty for the crops, the default."""
    return ", full camera frames" if images == "full" else ""


@dataclass
class EvalSettings:
    """What one evaluation run does.

    Attributes:
        variant: variant name or composite string.
        overrides: extra ``KEY=VALUE`` overrides (variant slots and build stages).
        seeds: seeds to repeat the whole build + estimation with.
        profile: build profile.
        query_masks: ``learned`` (the record's segmenter, realistic) or ``dataset`` (the test
            sequences' own masks).
        max_frames: evaluate at most this many frames per test sequence (evenly spaced; 0 = all).
        images: ``crops`` (the test crops) or ``full`` (the full camera frames, with the
            sequence's ``intrinsics.txt``; only with learned query masks, since the test
            sequences' masks are of the crops).
        overlays: overlay pictures written per object and seed (ground truth white, estimate green).
        workers: processes estimating frames in parallel (1: in this process; 0: one per CPU
            core); the numbers do not depend on it.
    """

    variant: str = "full"
    overrides: list[str] = field(default_factory=list)
    seeds: list[int] = field(default_factory=lambda: [0])
    profile: str = "default"
    query_masks: str = "learned"
    max_frames: int = 0
    images: str = "crops"
    overlays: int = 4
    workers: int = 1

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ConfigError("evaluation: at least one seed is needed (--seeds N with N >= 1)")
        if self.query_masks not in QUERY_MASKS:
            raise ConfigError(f"evaluation: query masks {self.query_masks!r} unknown; expected one of {list(QUERY_MASKS)}")
        if self.max_frames < 0:
            raise ConfigError(f"evaluation: max_frames must be >= 0 (0: all), got {self.max_frames}")
        if self.images not in IMAGES:
            raise ConfigError(f"evaluation: images {self.images!r} unknown; expected one of {list(IMAGES)}")
        if self.images == "full" and self.query_masks == "dataset":
            raise ConfigError("evaluation: the test sequences' masks are of the crops, not of the full frames; "
                              "estimate full frames with --query-masks learned")


def model_points(obj: ObjectData, n: int = 2000, seed: int = 0) -> np.ndarray:
    """(n, 3) evaluation points: mesh vertices (sub-sampled) or the box corners and edges."""
    if obj.model_path is not None and obj.model_path.is_file():
        import trimesh

        mesh = trimesh.load(obj.model_path, force="mesh")
        pts = np.asarray(mesh.vertices, dtype=np.float64)
        if len(pts) > n:
            pts = pts[np.random.default_rng(seed).choice(len(pts), n, replace=False)]
        return pts
    b = np.asarray(obj.box3d, dtype=np.float64)
    t = np.linspace(0, 1, 20)[:, None]
    return np.concatenate([b[i] * (1 - t) + b[j] * t for i in range(8) for j in range(i + 1, 8)])


def full_frame(seq: Sequence_, frame: Frame) -> Frame:
    """The full camera frame a test crop was cut from, as a frame of its own: its image
    (``color_full/``), the sequence's full-frame K (``intrinsics.txt``) and the same pose (a crop
    changes K, never the camera); no mask or projected box (those are of the crop).

    Raises:
        DataError: the sequence has no ``intrinsics.txt`` or the frame no full image.
    """
    if seq.full_K is None:
        raise DataError(seq.path / "intrinsics.txt", "missing: the full camera frames' intrinsics are needed to "
                        "estimate them (--images full); estimate the crops instead (--images crops)")
    if frame.full_image_path is None:
        raise DataError(seq.path / "color_full", f"no full camera frame of frame {frame.index} (--images full needs "
                        "color_full/{index}.png beside every crop)")
    return Frame(index=frame.index, image_path=frame.full_image_path, K=np.asarray(seq.full_K, np.float64),
                 T_cam_obj=frame.T_cam_obj)


def eval_frames(obj: ObjectData, settings: EvalSettings) -> list[tuple[Sequence_, Frame]]:
    """The test frames an evaluation estimates, with their sequences: ``settings.max_frames``
    of each test sequence (:func:`frame_subset`), as crops or as full frames (:func:`full_frame`).

    Raises:
        DataError: full frames asked for where a sequence lacks them.
    """
    frames = [(s, s.frames[i]) for s in obj.tests for i in frame_subset(len(s.frames), settings.max_frames)]
    if settings.images == "full":
        frames = [(s, full_frame(s, fr)) for s, fr in frames]
    return frames


def frame_subset(n: int, max_frames: int) -> list[int]:
    """Evenly spaced frame positions (all when ``max_frames`` is 0 or >= n)."""
    if max_frames <= 0 or max_frames >= n:
        return list(range(n))
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, max_frames)})


class Journal:
    """Append-only JSON-lines file of per-frame results, keyed for resuming."""

    def __init__(self, path: Path):
        self.path = path
        self.done: dict[str, dict[str, Any]] = {}
        if path.is_file():
            for line in path.read_text().splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut by an interruption
                self.done[row["key"]] = row

    def add(self, row: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a") as f:
            f.write(json.dumps(row) + "\n")
            f.flush()
        self.done[row["key"]] = row


def evaluate_object(
    obj: ObjectData,
    settings: EvalSettings,
    seed: int,
    store: RecordStore,
    journal: Journal,
    progress: Callable[[str, int, int, dict], None] | None = None,
    overlay_dir: Path | None = None,
    pool: FramePool | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Build/reuse the record of ``obj`` and estimate all its test frames for one seed.

    Args:
        pool: worker processes to estimate the frames in (None: in this process). The rows are
            the same either way.

    Returns:
        The per-frame rows (in frame order) and the build information (record path, seconds,
        stage timings).
    """
    from pgpose.build import apply_profile, build_object
    from pgpose.pose import PosePipeline

    frames = eval_frames(obj, settings)  # a missing full frame is an error before the build, not after it
    t0 = time.perf_counter()
    rec = build_object(obj, settings.variant, store=store, seed=seed, profile=settings.profile,
                       overrides=settings.overrides, progress=progress)
    build_s = time.perf_counter() - t0
    resolved, _ = apply_profile(settings.variant, settings.profile, settings.overrides)
    pts = model_points(obj)
    with_overlay = set(frame_subset(len(frames), settings.overlays)) if overlay_dir is not None and settings.overlays > 0 else set()
    digest = run_digest(resolved.to_dict(), rec.path.name, settings.query_masks, settings.images)
    keys = [f"{settings.variant}|{obj.name}|{seed}|{seq.name}|{fr.index}|{digest}" for seq, fr in frames]
    # rows of an earlier run are scored again, so one table never mixes two versions of the metrics
    rows: dict[int, dict[str, Any]] = {k: score_row(journal.done[key], pts) for k, key in enumerate(keys)
                                       if key in journal.done}
    todo = [k for k in range(len(frames)) if k not in rows]

    def report() -> None:
        if progress:
            ok = [bool(r["refined"] and r["refined"]["adds_0.1d"]) for r in rows.values()]
            progress(f"pose {obj.name}", len(rows), len(frames), {"acc": float(np.mean(ok)) * 100 if ok else 0.0})

    def finish(k: int, est: dict[str, Any]) -> None:
        seq, fr = frames[k]
        row = {
            "key": keys[k], "variant": settings.variant, "object": obj.name, "seed": seed, "sequence": seq.name,
            "frame": fr.index, "image": str(fr.image_path), "status": est["status"], "symmetric": obj.symmetric,
            "diameter": obj.diameter, "T_gt": fr.T_cam_obj.tolist(), "T_init": est["T_init"], "T_est": est["T_est"],
            "K": fr.K.tolist(), **est["info"],
        }
        score_row(row, pts)
        journal.add(row)
        rows[k] = row
        if k in with_overlay:
            T_est = None if est["T_est"] is None else np.asarray(est["T_est"])
            write_eval_overlay(overlay_dir / obj.name / f"seed{seed}_{seq.name}_{fr.index:04d}.png", fr.image(), fr.K,
                               fr.T_cam_obj, T_est, obj.box3d, row)
        report()

    report()
    if todo and pool is not None:
        jobs = [FrameJob(str(rec.path), resolved.to_dict(), settings.query_masks, frames[k][1]) for k in todo]
        for j, est in pool.run(jobs):
            finish(todo[j], est)
    elif todo:
        pipe = PosePipeline(rec, resolved, query_segmenter=settings.query_masks)
        for k in todo:
            finish(k, estimate_frame(pipe, frames[k][1], settings.query_masks))
    return [rows[k] for k in range(len(frames))], {"object": obj.name, "seed": seed, "record": str(rec.path),
                                                   "build_s": build_s, "build_timings": dict(rec.meta.timings)}


def run_digest(resolved: dict[str, Any], record_key: str, query_masks: str, images: str = "crops") -> str:
    """Ten hex digits naming what shapes a frame's estimate, for the journal's keys.

    A journal row is reused only by a run with the same resolved variant (every slot's config,
    ``--set`` overrides included), the same record (its key names the profile's stage settings
    and the seed), the same query masks and the same images (crops or full frames), so a run with
    other settings into the same output folder estimates its frames instead of reporting the
    earlier run's.
    """
    key = {"variant": resolved, "record": record_key, "query_masks": query_masks}
    if images != "crops":  # the crops' digest as before the choice existed: their journals stay valid
        key["images"] = images
    blob = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha1(blob.encode()).hexdigest()[:10]


def score_row(row: dict[str, Any], pts: np.ndarray) -> dict[str, Any]:
    """Score a journal row's poses (in place; returned too).

    Args:
        row: a journal row with ``T_gt``, ``K``, ``diameter``, ``symmetric``, ``T_init`` and
            ``T_est`` (None where there was no pose), and the ``initializer`` / ``refiner``
            summaries whose ``hypotheses`` carry ``T_cam_obj``.
        pts: (N, 3) model points in metres.

    Returns:
        ``row`` with ``init`` and ``refined`` set to :func:`~pgpose.eval.metrics.pose_errors`
        of the initial and final poses (None without one), and ``init_best`` /
        ``refined_best`` to :func:`best_hypothesis` of each with its stage's hypotheses.
    """
    if any(k not in row for k in ("T_gt", "K", "diameter", "symmetric")):
        return row  # a row of a journal older than these fields keeps the scores it was written with
    T_gt, K = np.asarray(row["T_gt"], np.float64), np.asarray(row["K"], np.float64)
    diameter, symmetric = float(row["diameter"]), bool(row["symmetric"])
    for tag, key in (("init", "T_init"), ("refined", "T_est")):
        T = row.get(key)
        row[tag] = None if T is None else _errors(pose_errors(np.asarray(T, np.float64), T_gt, pts, K, diameter, symmetric))
    for tag, key, part in (("init_best", "T_init", "initializer"), ("refined_best", "T_est", "refiner")):
        hyps = (row.get(part) or {}).get("hypotheses") or []
        row[tag] = best_hypothesis([row.get(key), *(h.get("T_cam_obj") for h in hyps)], T_gt, pts, K, diameter, symmetric)
    return row


def _errors(errs: dict[str, Any]) -> dict[str, float | bool]:
    return {n: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v)) for n, v in errs.items()}


def best_hypothesis(poses: Sequence[Any], T_gt: np.ndarray, pts: np.ndarray, K: np.ndarray, diameter: float,
                    symmetric: bool) -> dict[str, Any] | None:
    """The errors of the pose closest to the truth by ADD(S) among ``poses``.

    Args:
        poses: (4, 4) poses as arrays or nested lists; None entries are skipped.
        T_gt, pts, K, diameter, symmetric: as for :func:`~pgpose.eval.metrics.pose_errors`.

    Returns:
        :func:`~pgpose.eval.metrics.pose_errors` of that pose with ``hypothesis``, its index in
        ``poses``, or None when every entry is None.
    """
    best: dict[str, Any] | None = None
    for i, T in enumerate(poses):
        if T is None:
            continue
        errs = _errors(pose_errors(np.asarray(T, np.float64), T_gt, pts, K, diameter, symmetric))
        if best is None or errs["adds"] < best["adds"]:
            best = {**errs, "hypothesis": i}
    return best


def write_eval_overlay(path: Path, image: np.ndarray, K: np.ndarray, T_gt: np.ndarray, T_est: np.ndarray | None,
                       box3d: np.ndarray, row: dict[str, Any]) -> None:
    """Ground-truth box in white, the estimate in green (red when ADD(S) fails), with the error."""
    from pgpose.pose.overlay import draw_pose, put_label
    from pgpose.viz import write_png

    out = draw_pose(image, K, T_gt, box3d, color=(255, 255, 255), thickness=1)
    if T_est is not None:
        ok = bool(row["refined"] and row["refined"]["adds_0.1d"])
        out = draw_pose(out, K, T_est, box3d, color=(0, 220, 0) if ok else (230, 0, 0), thickness=2)
        label = f"ADD(S) {100 * row['refined']['adds'] / row['diameter']:.1f}% d"
    else:
        label = row["status"]
    put_label(out, label, scale=0.5, thickness=1)
    write_png(path, out)


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per-object and average rates (%) for the initial and refined poses, mean ± std over seeds;
    with ADD(S)@0.1d also for the best hypotheses (:data:`BEST_TAGS`) where every row has them."""
    out: dict[str, Any] = {"objects": {}, "average": {}}
    objects = list(dict.fromkeys(r["object"] for r in rows))
    seeds = sorted({r["seed"] for r in rows})

    def rate(rs: list[dict], tag: str, key: str) -> float:
        return 100.0 * float(np.mean([bool(r[tag] and r[tag][key]) for r in rs])) if rs else float("nan")

    def of(o: str, s: int) -> list[dict]:
        return [r for r in rows if r["object"] == o and r["seed"] == s]

    def stat(vals: list[float]) -> dict[str, float]:
        return {"mean": float(np.mean(vals)), "std": float(np.std(vals))}

    rated = [(tag, key) for tag in ("init", "refined") for key in RATE_KEYS]
    if rows and all(t in r for r in rows for t in BEST_TAGS):  # journals written before these tags lack them
        rated += [(tag, "adds_0.1d") for tag in BEST_TAGS]
    for o in objects:
        res: dict[str, Any] = {f"{tag}/{key}": stat([rate(of(o, s), tag, key) for s in seeds]) for tag, key in rated}
        rs = [r for r in rows if r["object"] == o]
        res["frames"] = len(rs) // max(len(seeds), 1)
        res["symmetric"] = any(bool(r.get("symmetric")) for r in rs)
        res["failed"] = sum(1 for r in rs if r["status"] != "ok")
        tim = [r.get("timings") or {} for r in rs]
        for stage in sorted({k for t in tim for k in t}):
            res[f"median_s/{stage}"] = float(np.median([t[stage] for t in tim if stage in t]))
        out["objects"][o] = res
    for tag, key in rated:  # the average is taken per seed over objects, then mean +- std over seeds
        out["average"][f"{tag}/{key}"] = stat([float(np.mean([rate(of(o, s), tag, key) for o in objects])) for s in seeds])
    return out
