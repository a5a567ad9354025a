"""``pgpose demo``: the main job on built-in synthetic data, end to end."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.console import Console

from pgpose.cli._common import err_console, stage_progress

#: The built-in demo: two low-texture objects, one planar and asymmetric, one symmetric.
DEMO_SHAPES = ["box", "bottle"]


def demo(
    out: Path = typer.Option(Path("demo-out"), "--out", help="Output folder (data, records, results, pictures)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the data, the builds and the estimation."),
    profile: str = typer.Option("quick", "--profile", help="Build profile: quick (about a minute per object) or default."),
    frames_ref: int = typer.Option(60, "--frames-ref", help="Reference frames per demo object."),
    frames_test: int = typer.Option(20, "--frames-test", help="Test frames per demo object."),
) -> None:
    """Synthesise the demo objects, build their records and render them."""
    from pgpose.build import build_object
    from pgpose.cli.render import render
    from pgpose.data.onepose import read_object
    from pgpose.data.synth import generate
    from pgpose.data.validate import check_dataset
    from pgpose.record import RecordStore

    console = Console()
    t0 = time.perf_counter()
    data = out / "data"
    store = RecordStore(out / "records")
    err_console.rule("1/3 synthesise the demo objects")
    dirs = generate(data, len(DEMO_SHAPES), seed, frames_ref, frames_test, 256, shapes=DEMO_SHAPES, progress=True)
    report = check_dataset(data)
    if not report.ok:
        for p in report.problems:
            err_console.print(f"[red]{p}")
        raise typer.Exit(2)
    err_console.rule("2/3 build the object records")
    with stage_progress() as cb:
        recs = [build_object(read_object(d), "full", store=store, seed=seed, profile=profile, progress=cb) for d in dirs]
    err_console.rule("3/3 render the records")
    for rec in recs:
        render(rec.meta.object_name, out / "renders" / rec.meta.object_name, store=out / "records", key=rec.meta.key,
               views=6, size=256)
    console.print(f"[bold green]demo done[/] in {time.perf_counter() - t0:.0f} s: data {data}, records {out / 'records'}, "
                  f"renders {out / 'renders'}/*/contact_sheet.png, data contact sheets {data}/*/contact_sheet.png")


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("demo")(demo)
