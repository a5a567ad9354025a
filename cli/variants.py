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
    if set_:
        raise typer.BadParameter("--set applies to one variant: name it, e.g. pgpose variants full --set "
                                 f"{set_[0]}", param_hint="--set")
    console = Console()
    table = Table(title="named variants (pgpose ablate --variant NAME)")
    table.add_column("variant", style="bold", no_wrap=True)
    table.add_column("repr+init+refiner", no_wrap=True)
    table.add_column("status")
    table.add_column("description (and the overrides that define it)", overflow="fold")
    for name, spec in _variants.NAMED.items():
        comps = {**_variants.DEFAULTS, **spec.components}
        try:
            _variants.resolve(spec)
            status = "[green]ready[/]"
        except PgposeError as e:
            status = f"[yellow]unavailable: {e}[/]"
        # overrides one per line and folded, never cut: they are the variant's definition
        sets = "".join(f"\n[dim]--set {o}[/]" for o in spec.overrides)
        table.add_row(name, "+".join(comps[s] for s in _variants.COMPOSITE_SLOTS), status, spec.description + sets)
    console.print(table)
    console.print("Composite strings such as [bold]pgs+pnp+gs[/] and [bold]--set slot.field=value[/] overrides are accepted everywhere a variant is.")


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("variants")(variants)
