"""``pgpose build``: the offline stage, a reference sequence -> an object record."""

from __future__ import annotations

from pathlib import Path

import typer
from pgpose.cli._common import err_console, find_object, open_store, stage_progress
from rich.table import Table

from pgpose.errors import RecordError


def build(
    data: Path = typer.Option(..., "--data", "-d", help="Object folder in OnePose layout (or a root holding several; then --object)."),
    object_name: str = typer.Option(None, "--object", "-o", help="Object name under --data (default: the only object)."),
    variant: str = typer.Option("full", "--variant", "-V", help="Named variant or composite 'repr+init+refiner'."),
    seed: int = typer.Option(0, "--seed", help="Seed of every stochastic step."),
    store: Path = typer.Option(None, "--store", help="Record store folder (default: $PGPOSE_STORE or the user cache)."),
    profile: str = typer.Option("default", "--profile", help="Build profile: quick or default."),
    set_: list[str] = typer.Option([], "--set", help="Override KEY=VALUE (variant slots or build stages)."),
    force: bool = typer.Option(False, "--force", help="Rebuild even when a matching record exists, and fit the Gaussians again instead of taking them from a record that differs only in its stages."),
) -> None:
    """Build (or reuse) the object record: segmentation, Gaussians, point cloud, templates.

    Interrupted builds (Ctrl-C, a kill) leave no partial record; running the same command
    again continues from the last checkpoint.
    """
    from pgpose.build import apply_profile, build_object, check_same_reference, matching_record, record_key
    from pgpose.correspondences.learned.stage import early_stop_note, training_summary

    obj = find_object(data, object_name)
    st = open_store(store)
    resolved, stage_cfgs = apply_profile(variant, profile, set_)
    key = record_key(resolved, stage_cfgs, seed)
    found = None if force else matching_record(st, obj.name, resolved, stage_cfgs, seed)
    if found is not None:
        try:
            rec = st.load(obj.name, found)  # the files are all there and match their checksums
        except RecordError as e:
            raise RecordError(e.path, f"{e.problem}; rebuild the record with --force") from None
        check_same_reference(rec, obj)
        err_console.print(f"[green]record exists[/] {st.path_for(obj.name, found)} (use --force to rebuild)")
        if found != key:
            err_console.print(f"  built before some of today's config fields existed (key {found}, today's {key}); "
                              "they are taken at their defaults, which keep the behaviour from before them",
                              highlight=False, soft_wrap=True)
        return
    resumed = st.checkpoint_dir(obj.name, key).names()
    if resumed:
        err_console.print(f"[yellow]resuming[/] from checkpoints: {', '.join(resumed)}")
    err_console.print(f"building [bold]{obj.name}[/] ({len(obj.reference.frames)} reference frames) variant={variant} profile={profile} seed={seed}")
    with stage_progress() as cb:
        rec = build_object(obj, variant, store=st, seed=seed, profile=profile, overrides=set_, progress=cb, force=force)
    err_console.print(f"record {rec.path}", markup=False, highlight=False, soft_wrap=True)
    t = Table(title="build stages")
    t.add_column("stage")
    t.add_column("seconds", justify="right")
    for k, v in rec.meta.timings.items():
        t.add_row(k, f"{v:.1f}")
    t.add_row("[bold]total", f"[bold]{sum(rec.meta.timings.values()):.1f}")
    err_console.print(t)
    lender = rec.meta.info.get("fit_reused_from")
    if lender:
        err_console.print(f"[green]fit reused[/] from record {lender} (same representation, segmenter, seed and data; "
                          f"--force fits again)")
    err_console.print(f"gaussians: {rec.gaussians.num}  points: {len(rec.points) if rec.points is not None else 0}  "
                      f"planes: {len(rec.planes) if rec.planes is not None else 0}")
    summary = training_summary(rec.path)
    if summary:
        err_console.print(summary)
    note = early_stop_note(rec.path)
    if note:
        err_console.print(f"[yellow]warning[/] {note}")


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command("build")(build)
