"""``pgpose synth``: write a synthetic low-texture dataset in the OnePose layout."""

from __future__ import annotations

import time
from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    """Add the ``synth`` command to ``app``."""

    @app.command("synth")
    def synth(
        out: Path = typer.Option(..., "--out", help="dataset root to write (object folders are replaced)"),
        objects: int = typer.Option(2, "--objects", help="number of objects (distinct shape families, cycling)"),
        seed: int = typer.Option(0, "--seed", help="random seed; the same seed gives byte-identical files"),
        frames_ref: int = typer.Option(60, "--frames-ref", help="frames of the reference sequence <name>-1"),
        frames_test: int = typer.Option(30, "--frames-test", help="frames of each test sequence"),
        size: int = typer.Option(512, "--size", help="side of the square crops color/{i}.png, pixels"),
        shapes: str = typer.Option("", "--shapes", help="comma-separated families (default: all, seeded order)"),
        test_sequences: int = typer.Option(1, "--test-sequences", help="number of test sequences <name>-2, ..."),
        workers: int = typer.Option(0, "--workers", min=0, help="rendering processes (0: up to 2)"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    ) -> None:
        """Render a synthetic low-texture dataset in the OnePose layout.

        Procedural boxes, brackets, wedges, cans, bottles, mugs, pipes and hammers, each with a
        reference and test sequences, masks, full frames and a contact sheet.
        """
        from pgpose.data.synth import FAMILIES, generate

        families = [s.strip() for s in shapes.split(",") if s.strip()] or None
        t0 = time.perf_counter()
        dirs = generate(out, objects, seed, frames_ref, frames_test, size, shapes=families, progress=not quiet,
                        test_sequences=test_sequences, workers=workers or None)
        typer.echo(f"wrote {len(dirs)} object(s) to {out} in {time.perf_counter() - t0:.1f} s: "
                   + ", ".join(d.name for d in dirs))
        if not quiet:
            typer.echo(f"families: {', '.join(FAMILIES)}; contact sheets: <object>/contact_sheet.png")
