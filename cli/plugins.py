"""``pgpose plugins``: registered components per kind, where they come from, failed plugins."""

from __future__ import annotations

import typer
from rich.console import Console
from rich.table import Table

from pgpose import config as _config
from pgpose import registry


def plugins(
    kind: str = typer.Option(None, "--kind", "-k", help="Only this component kind."),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Also list every config field with its default and help."),
) -> None:
    """List registered components per kind with their source, and plugins that failed to load."""
    console = Console()
    kinds = registry.kinds()
    if kind is not None and kind not in kinds:
        registry.get(kind, "")  # raises UnknownComponentError listing the kinds
    table = Table(title="pgpose components", show_lines=False)
    table.add_column("kind", style="cyan")
    table.add_column("name", style="bold")
    table.add_column("source")
    table.add_column("description")
    for k in [kind] if kind else sorted(kinds):
        for e in registry.entries(k):
            table.add_row(k, e.name, e.source, e.description)
            if verbose and e.config is not None:
                for fname, ftype, default, help_ in _config.describe(e.config):
                    table.add_row("", f"  .{fname}", f"{ftype} = {default!r}", help_)
    console.print(table)
    failures = registry.plugin_failures()
    if failures:
        ft = Table(title="plugins that failed to load", style="red")
        ft.add_column("entry point")
        ft.add_column("distribution")
        ft.add_column("error")
        for f in failures:
            ft.add_row(f"{f.name} = {f.value}", f.distribution, f.error)
        console.print(ft)
        console.print("[yellow]The components above are still available; fix or uninstall the broken plugin(s).[/]")


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("plugins")(plugins)
