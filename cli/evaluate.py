"""``pgpose eval`` and ``pgpose ablate``: the paper's Tables 1 and 2 on OnePose-layout data."""

from __future__ import annotations

from pathlib import Path

import typer
from pgpose.cli._common import err_console, open_store, output_folder, stage_progress
from rich.console import Console
from rich.table import Table

#: Help of the --workers option.
WORKERS_HELP = "Processes estimating frames in parallel (0: one per CPU core; 1: in this process). Same numbers either way."


#: Help of the --images option.
IMAGES_HELP = ("crops (the test crops, each with its K) or full (the full camera frames of color_full/ with "
               "the sequence's intrinsics.txt; learned query masks only).")


def _settings(variant: str, set_: list[str], seeds: int, profile: str, query_masks: str, max_frames: int, workers: int,
              images: str = "crops"):
    from pgpose.eval.runner import EvalSettings

    return EvalSettings(variant=variant, overrides=list(set_), seeds=list(range(seeds)), profile=profile,
                        query_masks=query_masks, max_frames=max_frames, workers=workers, images=images)


def print_summary(console: Console, summary: dict, title: str, n_seeds: int) -> None:
    """Table 1 style: ADD(S)@0.1d per object for init and refined (and their best hypotheses, where
    the summary has them), plus the cm-degree metrics."""
    from pgpose.eval.report import table_rows

    objs = list(summary["objects"])
    t = Table(title=title)
    t.add_column("ADD(S)@0.1d %")
    for o in objs:
        t.add_column(o, justify="right")
    t.add_column("Avg.", justify="right", style="bold")
    fmt = (lambda d: f"{d['mean']:.1f}±{d['std']:.1f}") if n_seeds > 1 else (lambda d: f"{d['mean']:.1f}")
    for tag, label in table_rows(summary):
        t.add_row(label, *(fmt(summary["objects"][o][f"{tag}/adds_0.1d"]) for o in objs), fmt(summary["average"][f"{tag}/adds_0.1d"]))
    for key in ("5cm5deg", "proj2d_5px"):
        t.add_row(f"refined {key}", *(fmt(summary["objects"][o][f"refined/{key}"]) for o in objs), fmt(summary["average"][f"refined/{key}"]))
    sym = [o for o in objs if summary["objects"][o].get("symmetric")]
    if sym:
        t.caption = f"{', '.join(sym)}: symmetric (ADD-S; cm-degree and Proj2D against the nearest symmetric equivalent)"
    console.print(t)


def eval_cmd(
    data: Path = typer.Option(..., "--data", "-d", help="OnePose-layout root holding object folders."),
    objects: str = typer.Option(None, "--objects", help="Comma-separated object names (default: all)."),
    variant: str = typer.Option("full", "--variant", "-V", help="Named variant or composite 'repr+init+refiner'."),
    seeds: int = typer.Option(1, "--seeds", min=1, help="Repeat build + estimation with seeds 0..N-1 (mean ± std)."),
    profile: str = typer.Option("default", "--profile", help="Build profile: quick or default."),
    out: Path = typer.Option(Path("runs/eval"), "--out", help="Output folder (results.json/.csv/.md, bop.csv, plots)."),
    store: Path = typer.Option(None, "--store", help="Record store folder."),
    query_masks: str = typer.Option("learned", "--query-masks", help="learned (the record's segmenter) or dataset (the test masks)."),
    max_frames: int = typer.Option(0, "--max-frames", min=0, help="At most this many frames per test sequence (0: all)."),
    images: str = typer.Option("crops", "--images", help=IMAGES_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override KEY=VALUE (variant slots or build stages)."),
    workers: int = typer.Option(0, "--workers", min=0, help=WORKERS_HELP),
) -> None:
    """Build (or reuse) each object's record, estimate every test frame, report Table 1.

    Interrupting and re-running the same command continues where it stopped.
    """
    from pgpose.eval.runner import images_label
    from pgpose.eval.session import run_eval

    settings = _settings(variant, set_, seeds, profile, query_masks, max_frames, workers, images)
    output_folder(out)
    with stage_progress() as cb:
        res = run_eval(data, settings, open_store(store), out, objects.split(",") if objects else None, cb)
    print_summary(Console(), res["summary"], f"{variant} ({profile} profile, {seeds} seed(s){images_label(images)})",
                  seeds)
    err_console.print(f"results: {out}/results.{{json,csv,md}}, bop.csv, adds_curve.png, per_object.png")


def ablate_cmd(
    data: Path = typer.Option(..., "--data", "-d", help="OnePose-layout root holding object folders."),
    variant: list[str] = typer.Option([], "--variant", "-V", help="Ablation row(s) to run (repeatable)."),
    all_: bool = typer.Option(False, "--all", help="Every row of the ablation table (pgpose variants)."),
    objects: str = typer.Option(None, "--objects", help="Comma-separated object names (default: all)."),
    seeds: int = typer.Option(1, "--seeds", min=1, help="Seeds per row (mean ± std)."),
    profile: str = typer.Option("default", "--profile", help="Build profile: quick or default."),
    out: Path = typer.Option(Path("runs/ablate"), "--out", help="Output folder; one sub-folder per row plus ablation.md."),
    store: Path = typer.Option(None, "--store", help="Record store folder (rows sharing a representation share records)."),
    query_masks: str = typer.Option("learned", "--query-masks", help="learned or dataset."),
    max_frames: int = typer.Option(0, "--max-frames", min=0, help="At most this many frames per test sequence (0: all)."),
    images: str = typer.Option("crops", "--images", help=IMAGES_HELP),
    workers: int = typer.Option(0, "--workers", min=0, help=WORKERS_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override KEY=VALUE for every row (e.g. corrnet.iterations=400)."),
) -> None:
    """The paper's Table 2: ADD(S)@0.1d of each ablation variant, per object and on average."""
    from pgpose.eval.ablation import run_ablation
    from pgpose.variants import ABLATION_ROWS

    rows = ABLATION_ROWS if all_ else variant
    if not rows:
        raise typer.BadParameter("give --variant NAME (repeatable) or --all")
    output_folder(out)
    with stage_progress() as cb:
        table = run_ablation(data, rows, seeds, profile, open_store(store), out, objects.split(",") if objects else None,
                             query_masks, max_frames, cb, workers, set_, images)
    Console().print(table)
    err_console.print(f"ablation table: {out}/ablation.md (.json, .csv); per-row results in {out}/<variant>/")


def register(app: typer.Typer) -> None:
    """Add the commands to ``app``."""
    app.command("eval")(eval_cmd)
    app.command("ablate")(ablate_cmd)
