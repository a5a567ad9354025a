"""``run_ablation``: the paper's Table 2 over named variants, reusing records across rows."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rich.table import Table

from pgpose.eval.runner import EvalSettings, images_label
from pgpose.eval.session import run_eval
from pgpose.eval.workers import FramePool, resolve_workers
from pgpose.record import RecordStore
from pgpose.record.atomic import atomic_write_text
from pgpose.variants import NAMED


def run_ablation(
    root: Path,
    variants: Sequence[str],
    seeds: int,
    profile: str,
    store: RecordStore,
    out: Path,
    objects: list[str] | None = None,
    query_masks: str = "learned",
    max_frames: int = 0,
    progress: Callable[[str, int, int, dict], None] | None = None,
    workers: int = 1,
    overrides: Sequence[str] = (),
    images: str = "crops",
) -> Table:
    """Evaluate every variant (records shared through the store), write ablation.{md,json,csv}.

    Args:
        workers: processes estimating frames in parallel (0: one per CPU core), shared by the rows.
        overrides: ``KEY=VALUE`` overrides applied to every row after the row's own (each key
            must exist in every row's components).
        images: ``crops`` or ``full`` (see :class:`~pgpose.eval.runner.EvalSettings`).

    Returns:
        A rich table of ADD(S)@0.1d (refined; the ``init`` column is the initial pose, ``best
        refined`` the refined hypothesis closest to the truth where the journal has them) and
        the median seconds per frame of the initialiser and the refiner together.
    """
    results = {}
    n = resolve_workers(workers)
    with contextlib.ExitStack() as stack:
        pool = stack.enter_context(FramePool(n)) if n > 1 else None
        for v in variants:
            settings = EvalSettings(variant=v, overrides=list(overrides), seeds=list(range(seeds)), profile=profile,
                                    query_masks=query_masks, max_frames=max_frames, workers=n, images=images)
            run = run_eval(root, settings, store, out / v, objects, progress, pool)
            results[v] = {**run["summary"], "median_s/init+refine": pose_seconds(run["rows"])}
    objs = list(next(iter(results.values()))["objects"])
    fmt = (lambda d: f"{d['mean']:.1f}±{d['std']:.1f}") if seeds > 1 else (lambda d: f"{d['mean']:.1f}")
    table = Table(title=f"Ablation, ADD(S)@0.1d % ({profile} profile, {seeds} seed(s){images_label(images)})",
                  caption="init: the initial poses' Avg.; best: the refined hypothesis closest to the truth, Avg.; "
                          "s: median seconds per frame, initialiser + refiner")
    table.add_column("variant", no_wrap=True)
    for o in objs:
        table.add_column(o, justify="right")
    table.add_column("Avg.", justify="right", style="bold")
    table.add_column("init", justify="right")
    table.add_column("best", justify="right")
    table.add_column("s", justify="right")
    md = ["| variant | " + " | ".join(objs) + " | Avg. | init Avg. | best refined | s / frame |",
          "|" + "---|" * (len(objs) + 5)]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["variant", "description", *objs, "avg", "init_avg", "refined_best_avg", "median_s_init_refine"])
    for v, s in results.items():
        cells = [fmt(s["objects"][o]["refined/adds_0.1d"]) for o in objs]
        avg, init = fmt(s["average"]["refined/adds_0.1d"]), fmt(s["average"]["init/adds_0.1d"])
        best_d = s["average"].get("refined_best/adds_0.1d")
        best = fmt(best_d) if best_d is not None else "-"
        secs = s["median_s/init+refine"]
        sec = f"{secs:.2f}" if secs is not None else "-"
        table.add_row(v, *cells, avg, init, best, sec)
        md.append(f"| {v} | " + " | ".join(cells) + f" | {avg} | {init} | {best} | {sec} |")
        w.writerow([v, NAMED[v].description if v in NAMED else "", *(s["objects"][o]["refined/adds_0.1d"]["mean"] for o in objs),
                    s["average"]["refined/adds_0.1d"]["mean"], s["average"]["init/adds_0.1d"]["mean"],
                    "" if best_d is None else best_d["mean"], "" if secs is None else round(secs, 4)])
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "ablation.md", "# Ablation (ADD(S)@0.1d %)\n\n" + "\n".join(md) + "\n")
    atomic_write_text(out / "ablation.csv", buf.getvalue())
    atomic_write_text(out / "ablation.json", json.dumps(results, indent=1))
    return table


def pose_seconds(rows: Sequence[dict[str, Any]]) -> float | None:
    """Median seconds per frame of the initialiser and the refiner together (the pose targets'
    time), over the rows whose initialiser ran; None where none did."""
    secs = [t["init"] + t.get("refine", 0.0) for t in (r.get("timings") or {} for r in rows) if "init" in t]
    return float(np.median(secs)) if secs else None
