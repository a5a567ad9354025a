"""One evaluation session over a dataset root: objects x seeds for one variant, then the report."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pgpose.data.onepose import find_objects, read_object
from pgpose.errors import DataError
from pgpose.eval.report import write_eval
from pgpose.eval.runner import EvalSettings, Journal, evaluate_object, summarize
from pgpose.eval.workers import FramePool, resolve_workers
from pgpose.record import RecordStore


def select_objects(root: Path, names: list[str] | None) -> list:
    """Objects under ``root``, optionally only those named (by object name or folder name).

    Raises:
        DataError: a requested name is not there (the available ones are listed).
    """
    objs = [read_object(p) for p in find_objects(root)]
    if not names:
        return objs
    known = {o.name: o for o in objs} | {o.path.name: o for o in objs}
    missing = [n for n in names if n not in known]
    if missing:
        raise DataError(root, f"no object(s) {missing}; available: {', '.join(o.name for o in objs)}")
    return [known[n] for n in names]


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

    objs = select_objects(root, objects)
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
    object_ids = {o.name: i + 1 for i, o in enumerate(objs)}
    settings_d = {"variant": settings.variant, "overrides": settings.overrides, "seeds": settings.seeds,
                  "profile": settings.profile, "query_masks": settings.query_masks, "max_frames": settings.max_frames, "overlays": settings.overlays,
                  "workers": workers,
                  "data": str(root)}
    paths = write_eval(out, rows, summary, builds, resolved.to_dict(), settings_d, object_ids)
    return {"summary": summary, "rows": rows, "builds": builds, "paths": paths}
