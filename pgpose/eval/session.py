"""One evaluation session over a dataset root: objects x seeds for one variant, then the report."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pgpose.data.onepose import find_objects, folder_object_name, read_object
from pgpose.errors import DataError
from pgpose.eval.report import write_eval
from pgpose.eval.runner import EvalSettings, Journal, eval_frames, evaluate_object, summarize
from pgpose.eval.workers import FramePool, resolve_workers
from pgpose.record import RecordStore


def select_objects(root: Path, names: list[str] | None) -> list:
    """Objects under ``root``, optionally only those named (by object name or folder name).

    Raises:
        DataError: a requested name is not there (the available ones are listed).
    """
    folders = find_objects(root)
    if names:  # only the chosen objects are read: a broken sibling does not stand in their way
        label = {f: folder_object_name(f) for f in folders}
        known = {label[f]: f for f in folders} | {f.name: f for f in folders}
        missing = [n for n in names if n not in known]
        if missing:
            raise DataError(root, f"no object(s) {missing}; available: {', '.join(label.values())}")
        folders = [known[n] for n in names]
    objs = [read_object(f) for f in folders]
    for o in objs:
        if not o.tests:
            raise DataError(o.path, f"no test sequence to evaluate; expected '{o.name}-2/' beside '{o.name}-1/'")
        for seq in o.tests:
            unposed = [f.index for f in seq.frames if f.T_cam_obj is None]
            if unposed:
                raise DataError(seq.path / "poses_ba", f"test frames {unposed[:5]}{' ...' if len(unposed) > 5 else ''} "
                                f"have no ground-truth pose ({unposed[0]}.txt); evaluation scores every test frame "
                                "against its pose (`pgpose pose` estimates frames without one)")
    return objs


def object_ids(objs: list) -> dict[str, int]:
    """BOP object ids: the number in each object folder's name (``0002-bottle-bottle`` -> 2),
    so an object keeps its id whichever objects a run selects; else its position (from 1)."""
    ids = {o.name: int(o.object_id) for o in objs if str(o.object_id).isdigit()}
    if len(set(ids.values())) == len(objs):
        return ids
    return {o.name: i + 1 for i, o in enumerate(objs)}


def run_eval(
    root: Path,
    settings: EvalSettings,
    store: RecordStore,
    out: Path,
    objects: list[str] | None = None,
    progress: Callable[[str, int, int, dict], None] | None = None,
    pool: FramePool | None = None,
) -> dict[str, Any]:
    """Evaluate ``settings.variant`` on the objects under ``root`` and write the report to ``out``.

    Args:
        pool: worker processes to share (else one is started for ``settings.workers`` > 1).

    Returns:
        ``{"summary": ..., "rows": ..., "builds": ..., "paths": ...}``.
    """
    from pgpose.build import apply_profile

    if out.exists() and not out.is_dir():
        raise DataError(out, "the output folder is a file; give --out a folder")
    objs = select_objects(root, objects)
    for obj in objs:  # every object's frames exist before any build starts
        eval_frames(obj, settings)
    resolved, _ = apply_profile(settings.variant, settings.profile, settings.overrides)
    journal = Journal(out / "journal.jsonl")
    rows, builds = [], []
    workers = resolve_workers(settings.workers)
    with contextlib.ExitStack() as stack:
        if pool is None and workers > 1:
            pool = stack.enter_context(FramePool(workers))
        for seed in settings.seeds:
            for obj in objs:
                r, b = evaluate_object(obj, settings, seed, store, journal, progress, out / "overlays", pool)
                rows += r
                builds.append(b)
    summary = summarize(rows)
    settings_d = {"variant": settings.variant, "overrides": settings.overrides, "seeds": settings.seeds,
                  "profile": settings.profile, "query_masks": settings.query_masks, "max_frames": settings.max_frames, "images": settings.images,
                  "overlays": settings.overlays,
                  "workers": workers,
                  "data": str(root)}
    paths = write_eval(out, rows, summary, builds, resolved.to_dict(), settings_d, object_ids(objs))
    return {"summary": summary, "rows": rows, "builds": builds, "paths": paths}
