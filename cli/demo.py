"""``pgpose demo``: the main job on built-in synthetic data, end to end."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from pgpose.cli._common import err_console, output_folder, stage_progress
from rich.console import Console

#: The built-in demo: two low-texture objects, one planar and asymmetric, one symmetric.
DEMO_SHAPES = ["box", "bottle"]


def demo(
    out: Path = typer.Option(Path("demo-out"), "--out", help="Output folder (data, records, results, pictures)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the data, the builds and the estimation."),
    profile: str = typer.Option("quick", "--profile", help="Build profile: quick (3-4 minutes per object on 2 cores) or default (5-7)."),
    frames_ref: int = typer.Option(60, "--frames-ref", help="Reference frames per demo object."),
    frames_test: int = typer.Option(16, "--frames-test", help="Test frames per demo object."),
    workers: int = typer.Option(0, "--workers", min=0, help="Processes estimating frames in parallel (0: one per CPU core)."),
    size: int = typer.Option(256, "--size", min=32, help="Crop size of the synthetic frames in pixels."),
    set_: list[str] = typer.Option([], "--set", help="Override KEY=VALUE for the builds and the estimation (repeatable)."),
) -> None:
    """Synthesise the demo objects, build their records, estimate the test frames, report ADD(S).

    Writes the data, the records, results.{json,csv,md}, bop.csv, plots, overlay pictures and
    RGB/depth/normal renders under ``--out``.
    """
    from pgpose.cli.evaluate import print_summary
    from pgpose.cli.render import write_renders

    from pgpose.data.synth import generate
    from pgpose.data.validate import check_dataset
    from pgpose.eval.runner import EvalSettings
    from pgpose.eval.session import run_eval
    from pgpose.record import RecordStore

    console = Console()
    t0 = time.perf_counter()
    data = output_folder(out) / "data"
    store = RecordStore(out / "records")
    err_console.rule("1/3 synthesise the demo objects")
    dirs = generate(data, len(DEMO_SHAPES), seed, frames_ref, frames_test, size, shapes=DEMO_SHAPES, progress=True)
    report = check_dataset(data)
    if not report.ok:
        for p in report.problems:
            err_console.print(f"[red]{p}")
        raise typer.Exit(2)
    n_frames = sum(o.frames for o in report.objects)
    err_console.print(f"{len(dirs)} objects, {n_frames} frames in {data}: {', '.join(d.name for d in dirs)} "
                      "(a contact sheet in each)", highlight=False, soft_wrap=True)
    err_console.rule("2/3 build the records and estimate every test frame")
    settings = EvalSettings(variant="full", overrides=list(set_), seeds=[seed], profile=profile, query_masks="learned",
                            overlays=6, workers=workers)
    with stage_progress() as cb:
        res = run_eval(data, settings, store, out / "results", None, cb)
    err_console.rule("3/3 render the records")
    for b in res["builds"]:
        rec_path = Path(b["record"])
        write_renders(store.load(b["object"], rec_path.name), out / "renders" / b["object"], views=6, size=256)
    print_summary(console, res["summary"], f"demo: full variant ({profile} profile), {len(dirs)} objects", 1)
    console.print(f"[bold green]demo done[/] in {time.perf_counter() - t0:.0f} s")
    console.print(f"  results   {out / 'results'}/results.md, results.json, results.csv, bop.csv", soft_wrap=True)
    console.print(f"  plots     {out / 'results'}/adds_curve.png, per_object.png", soft_wrap=True)
    console.print(f"  overlays  {out / 'results'}/overlays/<object>/*.png (white: ground truth, green/red: estimate)", soft_wrap=True)
    console.print(f"  renders   {out / 'renders'}/<object>/contact_sheet.png; data sheets {data}/<object>/contact_sheet.png", soft_wrap=True)


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("demo")(demo)
