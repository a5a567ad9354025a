"""``pgpose check``: validate a OnePose-layout dataset and summarise it."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    """Add the ``check`` command to ``app``."""

    @app.command("check")
    def check(
        data: Path = typer.Argument(None, help="dataset root or one object folder", show_default=False),
        data_option: Path = typer.Option(None, "--data", help="the same folder as an option, as other commands take it"),
        full_decode: bool = typer.Option(False, "--full-decode", help="decode every image (slower than header checks)"),
    ) -> None:
        """Check a OnePose-layout dataset and summarise it.

        Prints one table row per object (seqs: sequences, full: frames with a full camera frame,
        sym: symmetric, diameter source: diameter.txt, model or box diagonal), then every problem
        on its own line; exit code 2 when there are problems.
        """
        from rich.console import Console
        from rich.table import Table

        from pgpose.data.validate import check_dataset

        if data is not None and data_option is not None and data != data_option:
            raise typer.BadParameter(f"two folders given: {data} and --data {data_option}; give one", param_hint="DATA")
        data = data if data is not None else data_option
        if data is None:
            raise typer.BadParameter("give the dataset folder, as DATA or --data", param_hint="DATA")
        report = check_dataset(data, full_decode=full_decode)
        if report.objects:
            table = Table(title=str(data))
            table.add_column("object", no_wrap=True)
            for col in ("seqs", "frames", "masks", "full", "sym", "diameter"):
                table.add_column(col, justify="right", no_wrap=True)
            short = {"diameter.txt": "txt", "box": "box"}
            for r in report.objects:
                sym = "?" if r.symmetric is None else ("yes" if r.symmetric else "no")
                src = short.get(r.diameter_source, "model")
                diam = "?" if r.diameter is None else f"{r.diameter * 100:.1f} cm ({src})"
                table.add_row(r.object, str(r.sequences), str(r.frames), str(r.masks), str(r.full_frames), sym, diam)
            Console().print(table)
        for problem in report.problems:
            typer.secho(f"error: {problem}", fg="red")
        if report.problems:
            typer.echo(f"{len(report.problems)} problem(s) found")
            raise typer.Exit(2)
        typer.echo(f"ok: {len(report.objects)} object(s), no problems")
