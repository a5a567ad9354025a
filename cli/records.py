"""``pgpose records``: what the record store holds, and deleting records from it."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from pgpose.cli._common import err_console, open_store
from rich import box
from rich.console import Console
from rich.table import Table

from pgpose import variants as _variants
from pgpose.errors import ConfigError


def _size(n: int) -> str:
    return f"{n / 2**20:.1f} MB" if n < 2**30 else f"{n / 2**30:.2f} GB"


def _when(iso: str) -> str:
    return iso[:16].replace("T", " ") if iso else "?"


def _split(target: str) -> tuple[str, str | None]:
    name, _, key = target.partition("/")
    if not name or (key == "" and target.endswith("/")):
        raise ConfigError(f"--remove {target!r}: expected OBJECT or OBJECT/KEY (the keys are listed by pgpose records)")
    return name, key or None


def records(
    object_: str = typer.Option(None, "--object", "-o", help="Only this object's records."),
    store: Path = typer.Option(None, "--store", help="Record store folder (default: $PGPOSE_STORE or the user cache)."),
    remove: list[str] = typer.Option([], "--remove", help="Delete OBJECT/KEY, or every record and interrupted "
                                                          "build of OBJECT (repeatable)."),
    json_: bool = typer.Option(False, "--json", help="Print the listing as one JSON object on stdout."),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Also the reference frame count and the data built from."),
) -> None:
    """List the records in the store (object, key, variant, profile, created, size), or delete some."""
    st = open_store(store)
    if remove:
        for target in remove:
            name, key = _split(target)
            for k in st.delete(name, key):
                err_console.print(f"removed {name}/{k}")
        return
    recs = [r for r in st.list() if object_ in (None, r.object_name)]
    pending = [b for b in st.interrupted() if object_ in (None, b.object_name)]
    if json_:
        typer.echo(json.dumps({
            "store": str(st.root),
            "records": [{"object": r.object_name, "key": r.key, "path": str(r.path), "variant": r.variant,
                         "overrides": r.overrides, "profile": r.profile, "seed": r.seed, "source": r.source,
                         "reference_frames": r.reference_frames, "created": r.created, "size_bytes": r.size_bytes,
                         "error": r.error} for r in recs],
            "interrupted": [{"object": b.object_name, "key": b.key, "path": str(b.path), "stages": b.stages,
                             "modified": b.modified, "size_bytes": b.size_bytes} for b in pending],
        }, indent=2))
        return
    console = Console()
    if not recs and not pending:
        which = f"of {object_!r} " if object_ else ""
        console.print(f"no records {which}in {st.root}; build one with: pgpose build --data OBJ_DIR [--store DIR]")
        return
    if recs:
        table = Table(title=f"records in {st.root}", box=box.SIMPLE_HEAD, pad_edge=False, title_justify="left")
        table.add_column("object", no_wrap=True)
        table.add_column("key", no_wrap=True)
        table.add_column("variant (profile)", overflow="fold")
        table.add_column("created (UTC)", no_wrap=True)
        table.add_column("size", justify="right", no_wrap=True)
        if verbose:
            table.add_column("frames", justify="right")
            table.add_column("built from", overflow="fold")
        for r in recs:
            if r.error is not None:
                table.add_row(r.object_name, r.key, f"[red]unreadable: {r.error}[/]", "", _size(r.size_bytes),
                              *(["", ""] if verbose else []))
                continue
            own = _variants.NAMED[r.variant].overrides if r.variant in _variants.NAMED else ()
            extra = [o for o in r.overrides if o not in own]  # beyond the named variant's own definition
            variant = f"{r.variant} ({r.profile or '?'})" + "".join(f"\n[dim]--set {o}[/]" for o in extra)
            table.add_row(r.object_name, r.key, variant, _when(r.created), _size(r.size_bytes),
                          *([str(r.reference_frames or "?"), r.source] if verbose else []))
        console.print(table)
    if pending:
        table = Table(title="interrupted builds (pgpose build with the same options resumes them)", box=box.SIMPLE_HEAD,
                      pad_edge=False, title_justify="left")
        for col in ("object", "key", "checkpoints", "last saved (UTC)", "size"):
            table.add_column(col, no_wrap=col != "checkpoints")
        for b in pending:
            table.add_row(b.object_name, b.key, ", ".join(b.stages), _when(b.modified), _size(b.size_bytes))
        console.print(table)
    console.print(f"{len(recs)} record(s), {_size(sum(r.size_bytes for r in recs))}; delete with "
                  "[bold]pgpose records --remove OBJECT/KEY[/]")


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("records")(records)
