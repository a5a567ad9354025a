"""``pgpose variants``: named variants (the paper's ablation rows) and what they resolve to."""

from __future__ import annotations

import json

import typer
from rich.console import Console
from rich.table import Table

from pgpose import variants as _variants
from pgpose.errors import PgposeError


def variants(
    variant: str = typer.Argument(None, help="Show one variant (a name or 'repr+init+refiner') fully resolved, as JSON."),
    set_: list[str] = typer.Option([], "--set", help="Override KEY=VALUE, e.g. representation.coplanarity_weight=0."),
) -> None:
    """List the named variants, or print one resolved variant as JSON."""
    if variant is not None:
        typer.echo(json.dumps(_variants.resolve(variant, set_).to_dict(), indent=2, sort_keys=True))
        return
    console = Console()
    table = Table(title="named variants (pgpose ablate --variant NAME)")
    table.add_column("variant", style="bold")
    for slot in _variants.COMPOSITE_SLOTS:
        table.add_column(slot)
    table.add_column("overrides")
    table.add_column("status")
    table.add_column("description")
    for name, spec in _variants.NAMED.items():
        comps = {**_variants.DEFAULTS, **spec.components}
        try:
            _variants.resolve(spec)
            status = "[green]ready[/]"
        except PgposeError as e:
            status = f"[yellow]unavailable: {e}[/]"
        table.add_row(
            name, *(comps[s] for s in _variants.COMPOSITE_SLOTS), " ".join(spec.overrides) or "-", status, spec.description
        )
    console.print(table)
    console.print("Composite strings such as [bold]pgs+pnp+gs[/] and [bold]--set slot.field=value[/] overrides are accepted everywhere a variant is.")


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("variants")(variants)
