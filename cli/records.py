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
    """Decimal units, as ``du --si`` and file managers print them."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


def _when(iso: str) -> str:
    return iso[:16].replace("T", " ") if iso else "?"


def _split(target: str) -> tuple[str, str | None]:
    name, _, key = target.partition("/")
    if not name or (key == "" and target.endswith("/")):
        raise ConfigError(f"--remove {target!r}: expected OBJECT or OBJECT/KEY (the keys are listed by pgpose records)")
    return name, key or None


def _variant_cell(r, verbose: bool) -> str:
    """The variant with its profile, the ``--set`` overrides beyond the named variant's own, and
    with ``verbose`` the reference frames and the data on a dim line of their own."""
    own = _variants.NAMED[r.variant].overrides if r.variant in _variants.NAMED else ()
    cell = f"{r.variant} ({r.profile or '?'})" + "".join(f"\n[dim]--set {o}[/]" for o in r.overrides if o not in own)
    if verbose:
        cell += f"\n[dim]{r.reference_frames or '?'} frames of {r.source}[/]"
    return cell


def records(
    object_: str = typer.Option(None, "--object", "-o", help="Only this object's records."),
    store: Path = typer.Option(None, "--store", help="Record store folder (default: $PGPOSE_STORE or the user cache)."),
    remove: list[str] = typer.Option([], "--remove", help="Delete OBJECT/KEY, or every record and unfinished build "
                                                          "of OBJECT (repeatable)."),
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
    pending = st.unfinished(object_)
    if json_:
        typer.echo(json.dumps({
            "store": str(st.root),
            "records": [{"object": r.object_name, "key": r.key, "path": str(r.path), "variant": r.variant,
                         "overrides": r.overrides, "profile": r.profile, "seed": r.seed, "source": r.source,
                         "reference_frames": r.reference_frames, "created": r.created, "size_bytes": r.size_bytes,
                         "error": r.error} for r in recs],
            "unfinished": [{"object": b.object_name, "key": b.key, "path": str(b.path), "stages": b.stages,
                            "modified": b.modified, "size_bytes": b.size_bytes, "running_pid": b.running_pid}
                           for b in pending],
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
        table.add_column("variant (profile)", overflow="fold", min_width=20)
        table.add_column("created (UTC)", no_wrap=True)
        table.add_column("size", justify="right", no_wrap=True)
        for r in recs:
            if r.error is not None:  # the problem without the path, which is the row's object/key
                problem = r.error.split(": ", 1)[1] if ": " in r.error else r.error
                table.add_row(r.object_name, r.key, f"[red]unreadable: {problem}[/]", "", _size(r.size_bytes))
                continue
            table.add_row(r.object_name, r.key, _variant_cell(r, verbose), _when(r.created), _size(r.size_bytes))
        console.print(table)
    if pending:
        table = Table(title="unfinished builds (interrupted ones resume when pgpose build runs again with the same "
                            "options)", box=box.SIMPLE_HEAD, pad_edge=False, title_justify="left")
        for col in ("object", "key", "state", "checkpoints", "last saved (UTC)", "size"):
            table.add_column(col, no_wrap=col not in ("checkpoints", "state"))
        for b in pending:
            state = "interrupted" if b.running_pid is None else f"[yellow]running (pid {b.running_pid})[/]"
            table.add_row(b.object_name, b.key, state, ", ".join(b.stages), _when(b.modified), _size(b.size_bytes))
        console.print(table)
    total = sum(r.size_bytes for r in recs) + sum(b.size_bytes for b in pending)
    console.print(f"{len(recs)} record(s), {len(pending)} unfinished build(s), {_size(total)}; delete with "
                  "[bold]pgpose records --remove OBJECT/KEY[/]")


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("records")(records)
