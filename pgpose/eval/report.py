"""Result files of an evaluation: JSON, CSV, Markdown tables, BOP CSV and plots."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pgpose.eval.runner import BEST_TAGS, RATE_KEYS
from pgpose.record.atomic import atomic_write_text


def _pm(d: dict[str, float], n_seeds: int) -> str:
    return f"{d['mean']:.1f} ± {d['std']:.1f}" if n_seeds > 1 else f"{d['mean']:.1f}"


def table_rows(summary: dict[str, Any], variant: str = "") -> list[tuple[str, str]]:
    """``(tag, label)`` of the ADD(S)@0.1d rows: the initial and refined poses and, where the
    summary has them, the best hypothesis of each (:data:`~pgpose.eval.runner.BEST_TAGS`)."""
    name = f"{variant} " if variant else ""
    rows = [("init", f"{name}init"), ("refined", variant or "refined")]
    if all(f"{t}/adds_0.1d" in summary["average"] for t in BEST_TAGS):
        rows += [("init_best", f"{name}init, best hypothesis"), ("refined_best", f"{name}refined, best hypothesis")]
    return rows


def table1_markdown(summary: dict[str, Any], variant: str, n_seeds: int) -> str:
    """The paper's Table 1 layout: ADD(S)@0.1d per object, init and refined rows, plus other metrics."""
    objs = list(summary["objects"])
    head = ["", *objs, "Avg."]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for tag, label in table_rows(summary, variant):
        cells = [_pm(summary["objects"][o][f"{tag}/adds_0.1d"], n_seeds) for o in objs]
        cells.append(_pm(summary["average"][f"{tag}/adds_0.1d"], n_seeds))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    out = "### ADD(S)@0.1d (%)\n\n" + "\n".join(lines) + "\n\n### Refined poses, other metrics (%)\n\n"
    keys = [k for k in RATE_KEYS if k != "adds_0.1d"]
    head = ["object", *keys, "frames", "failed"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for o in objs:
        s = summary["objects"][o]
        rows.append(f"| {o} | " + " | ".join(_pm(s[f"refined/{k}"], n_seeds) for k in keys) + f" | {s['frames']} | {s['failed']} |")
    rows.append("| Avg. | " + " | ".join(_pm(summary["average"][f"refined/{k}"], n_seeds) for k in keys) + " | | |")
    sym = [o for o in objs if summary["objects"][o].get("symmetric")]
    note = (f"\n{', '.join(sym)}: symmetric, so these errors are taken against the ground truth turned by the "
            "object's symmetry to the pose nearest the estimate, as ADD-S is.\n") if sym else ""
    return out + "\n".join(rows) + "\n" + note


def rows_csv(rows: Sequence[dict[str, Any]]) -> str:
    """One CSV line per (frame, seed): errors of the initial and refined poses and timings."""
    buf = io.StringIO()
    fields = ["variant", "object", "seed", "sequence", "frame", "status"]
    errors = [(t, k) for t in ("init", "refined") for k in ("adds", "re_deg", "te_cm", "proj2d_px", "adds_0.1d")]
    errors += [(t, k) for t in BEST_TAGS if any(t in r for r in rows) for k in ("adds", "adds_0.1d", "hypothesis")]
    fields += [f"{t}_{k}" for t, k in errors]
    stages = sorted({k for r in rows for k in (r.get("timings") or {})})
    fields += [f"time_{s}" for s in stages]
    scores = sorted({k for r in rows for k in (r.get("quality") or {})})
    fields += [f"quality_{q}" for q in scores]
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    for r in rows:
        line = {k: r[k] for k in fields[:6]}
        for t, k in errors:
            line[f"{t}_{k}"] = r[t][k] if r.get(t) else ""
        for s in stages:
            line[f"time_{s}"] = (r.get("timings") or {}).get(s, "")
        for q in scores:
            line[f"quality_{q}"] = (r.get("quality") or {}).get(q, "")
        w.writerow(line)
    return buf.getvalue()


#: Relit-score cut-offs of the confidence table.
CONFIDENCE_CUTS = (0.2, 0.3, 0.5)


def confidence_markdown(rows: Sequence[dict[str, Any]], cuts: Sequence[float] = CONFIDENCE_CUTS) -> str:
    """How far the refined poses' relit score (``quality.relit``) tells right poses from wrong.

    For each cut-off: the share of frames whose pose scores at or below it, the ADD(S)@0.1d
    rate among those, and the share of all right poses they hold. Empty when no row has a score.
    """
    scored = [((r.get("quality") or {}).get("relit"), bool(r.get("refined") and r["refined"].get("adds_0.1d")))
              for r in rows]
    scored = [(q, ok) for q, ok in scored if q is not None]
    if not scored:
        return ""
    right = sum(ok for _, ok in scored)
    lines = ["| relit <= | poses kept | ADD(S)@0.1d of those | right poses kept |", "|---|---|---|---|"]
    for c in (*cuts, float("inf")):
        kept = [ok for q, ok in scored if q <= c]
        rate = f"{100.0 * sum(kept) / len(kept):.1f}" if kept else "-"
        share = f"{100.0 * sum(kept) / right:.1f}" if right else "-"
        label = "any" if c == float("inf") else f"{c:g}"
        lines.append(f"| {label} | {100.0 * len(kept) / len(rows):.1f} | {rate} | {share} |")
    return ("### Confidence of the refined poses (%)\n\nThe relit score: the share of the crop's appearance the "
            "render at the pose cannot explain under any directional light (`quality.relit`).\n\n"
            + "\n".join(lines) + "\n")


def bop_csv(rows: Sequence[dict[str, Any]], object_ids: dict[str, int], seed: int | None = None) -> str:
    """Estimates in the BOP challenge format ``scene_id,im_id,obj_id,score,R,t,time``.

    ``R`` is row-major (9 numbers separated by spaces), ``t`` in millimetres, ``time`` the
    seconds spent on the image. Scenes are numbered by test sequence, images by frame index.
    ``score`` is ``1 - quality.relit`` where the pose has a relit score (see
    :func:`confidence_markdown`), else 1 for an estimate with status ``ok``.
    """
    buf = io.StringIO()
    buf.write("scene_id,im_id,obj_id,score,R,t,time\n")
    for r in rows:
        if r.get("T_est") is None or (seed is not None and r["seed"] != seed):
            continue
        T = np.asarray(r["T_est"])
        R = " ".join(f"{v:.8f}" for v in T[:3, :3].reshape(-1))
        t = " ".join(f"{v:.4f}" for v in T[:3, 3] * 1000.0)
        scene = int(r["sequence"].rsplit("-", 1)[1])
        score = 1.0 if r["status"] == "ok" else 0.0
        relit = (r.get("quality") or {}).get("relit")
        if relit is not None:
            score = round(min(max(1.0 - float(relit), 0.0), 1.0), 4)
        tim = r.get("timings") or {}
        time_s = tim.get("total", sum(tim.values()))
        buf.write(f"{scene},{r['frame']},{object_ids[r['object']]},{score},{R},{t},{time_s:.4f}\n")
    return buf.getvalue()


def _save_figure(fig: Any, path: Path) -> None:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    from pgpose.record.atomic import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plot_results(rows: Sequence[dict[str, Any]], summary: dict[str, Any], out: Path, title: str) -> list[Path]:
    """ADD(S) accuracy-threshold curves and per-object bars (their values on top; error bars,
    the std over seeds, where there are several) as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, ax = plt.subplots(figsize=(5.5, 4))
    thr = np.linspace(0, 0.3, 61)
    diam = {r["object"]: r.get("diameter") for r in rows}
    for tag, style in (("init", "--"), ("refined", "-")):
        errs = np.array([r[tag]["adds"] / diam[r["object"]] if r.get(tag) and diam[r["object"]] else np.inf for r in rows])
        ax.plot(thr, [100 * np.mean(errs < t) for t in thr], style, label=tag)
    ax.axvline(0.1, color="grey", lw=0.8)
    ax.set_xlabel("ADD(S) threshold (fraction of diameter)")
    ax.set_ylabel("accuracy (%)")
    ax.set_ylim(0, 100)
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    paths.append(out / "adds_curve.png")
    _save_figure(fig, paths[-1])

    objs = list(summary["objects"])
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(objs) + 2), 4))
    x = np.arange(len(objs) + 1)
    for i, tag in enumerate(("init", "refined")):
        vals = [summary["objects"][o][f"{tag}/adds_0.1d"]["mean"] for o in objs] + [summary["average"][f"{tag}/adds_0.1d"]["mean"]]
        errs = [summary["objects"][o][f"{tag}/adds_0.1d"]["std"] for o in objs] + [summary["average"][f"{tag}/adds_0.1d"]["std"]]
        spread = errs if any(e > 0 for e in errs) else None  # error bars only where seeds disagree
        bars = ax.bar(x + (i - 0.5) * 0.38, vals, 0.38, yerr=spread, label=tag, capsize=3)
        ax.bar_label(bars, fmt="%.0f", fontsize=7, padding=2)
    ax.set_xticks(x, [*objs, "avg"])
    ax.set_ylabel("ADD(S)@0.1d (%)")
    ax.set_ylim(0, 115)  # room above 100 for the values and the legend
    ax.set_yticks(range(0, 101, 20))
    ax.set_title(title)
    ax.legend(loc="upper left", ncol=2, fontsize=8)
    fig.tight_layout()
    paths.append(out / "per_object.png")
    _save_figure(fig, paths[-1])
    return paths


def _settings_line(settings: dict[str, Any]) -> str:
    """The run's profile and its ``--set`` overrides (variant slots and build stages), for the
    top of results.md (the variant name alone does not say what was overridden)."""
    parts = [f"profile {settings['profile']}"] if settings.get("profile") else []
    if settings.get("images") == "full":
        parts.append("full camera frames (`color_full/` with `intrinsics.txt`)")
    if settings.get("overrides"):
        parts.append("overrides " + ", ".join(f"`--set {o}`" for o in settings["overrides"]))
    return ("; ".join(parts) + "\n\n") if parts else ""


def write_eval(out: Path, rows: list[dict[str, Any]], summary: dict[str, Any], builds: list[dict[str, Any]],
               variant: dict[str, Any], settings: dict[str, Any], object_ids: dict[str, int]) -> list[Path]:
    """Write results.json/.csv/.md, bop.csv, variant.json and the plots; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    n_seeds = len(settings.get("seeds", [0]))
    payload = {"settings": settings, "variant": variant, "summary": summary, "builds": builds, "frames": rows}
    paths = [
        atomic_write_text(out / "results.json", json.dumps(payload, indent=1)),
        atomic_write_text(out / "results.csv", rows_csv(rows)),
        atomic_write_text(out / "results.md", f"# {settings.get('variant')}\n\n" + _settings_line(settings)
                          + table1_markdown(summary, settings.get("variant", ""), n_seeds)
                          + ("\n" + conf if (conf := confidence_markdown(rows)) else "")),
        atomic_write_text(out / "bop.csv", bop_csv(rows, object_ids, seed=settings.get("seeds", [0])[0])),
        atomic_write_text(out / "variant.json", json.dumps(variant, indent=2, sort_keys=True)),
    ]
    paths += plot_results(rows, summary, out, settings.get("variant", ""))
    return paths
