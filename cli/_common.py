"""Helpers shared by the CLI commands: progress bars, store and object resolution."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from pathlib import Path

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from pgpose.errors import DataError
from pgpose.record import RecordStore, resolve_root
from pgpose.types import ObjectData

#: Console for human-readable output (stderr, so ``--json`` output on stdout stays clean).
err_console = Console(stderr=True)


def open_store(store: Path | None) -> RecordStore:
    """The record store from ``--store``, ``PGPOSE_STORE`` or the user cache folder."""
    return RecordStore(resolve_root(store))


def output_folder(path: Path, option: str = "--out") -> Path:
    """``path`` created (with its parents) and checked writable, before any work is done.

    Raises:
        DataError: ``path`` is a file, or cannot be created or written.
    """
    import tempfile

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise DataError(path, f"{option} must be a folder, and this is a file")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".pgpose-write-test-"):
            pass
    except OSError as e:
        raise DataError(path, f"{option}: cannot create or write this folder ({e.strerror or e})") from None
    return path


def find_object(data: Path, name: str | None) -> ObjectData:
    """The object folder ``data`` itself, or the object called ``name`` under the root ``data``.

    Raises:
        DataError: no object, or several and none selected / the name is unknown.
    """
    from pgpose.data.onepose import find_objects, folder_object_name, read_object

    folders = find_objects(data)
    names = {f: folder_object_name(f) for f in folders}
    if name is not None:  # only the chosen object is read: a broken sibling does not stand in its way
        hits = [f for f in folders if name in (names[f], f.name)]
        if not hits:
            raise DataError(data, f"no object named {name!r}; objects here: {', '.join(names.values()) or 'none'}")
        return read_object(hits[0])
    if len(folders) != 1:
        raise DataError(data, f"holds {len(folders)} objects ({', '.join(names.values())}); choose one with --object")
    return read_object(folders[0])


@contextlib.contextmanager
def stage_progress(console: Console | None = None, transient: bool = False) -> Iterator:
    """A rich progress display and a ``(stage, step, total, logs)`` callback that feeds it.

    Where ``console`` is not a terminal (output piped or sent to a log file) a live display
    would come out as one cut-off frame, so the callback prints plain lines instead
    (:class:`LineProgress`).
    """
    console = console or err_console
    if not console.is_terminal:
        yield LineProgress(console)
        return
    columns = [
        TextColumn("[bold cyan]{task.description:<12}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    ]
    with Progress(*columns, console=console, transient=transient) as progress:
        tasks: dict[str, int] = {}
        last = [0.0]

        def callback(stage: str, step: int, total: int, logs: dict) -> None:
            if stage not in tasks:
                tasks[stage] = progress.add_task(stage, total=total, info="")
            now = time.monotonic()
            if step < total and now - last[0] < 0.1:
                return
            last[0] = now
            progress.update(tasks[stage], completed=step, total=total, info=_progress_info(logs))

        yield callback


#: Log fields shown beside a stage's progress.
_SHOWN = ("loss", "photo", "plane", "gaussians", "points", "acc", "reused")


def _progress_info(logs: dict) -> str:
    return " ".join(f"{k}={v:.4g}" if isinstance(v, (int, float)) else f"{k}={v}" for k, v in logs.items()
                    if k in _SHOWN)


class LineProgress:
    """The ``(stage, step, total, logs)`` progress callback for a log file: one plain line when
    a stage starts, at each tenth of its steps and when it ends, with the elapsed time."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self._decile: dict[str, int] = {}
        self._start: dict[str, float] = {}

    def __call__(self, stage: str, step: int, total: int, logs: dict) -> None:
        now = time.monotonic()
        first = stage not in self._start
        if first:
            self._start[stage] = now
            self._decile[stage] = -1
        decile = 10 if total <= 0 or step >= total else int(10 * step / total)
        if not first and decile <= self._decile[stage]:
            return
        self._decile[stage] = decile
        info = _progress_info(logs)
        elapsed = now - self._start[stage]
        self.console.print(f"{stage} {step}/{total}{' ' + info if info else ''} ({elapsed:.0f} s)",
                           markup=False, highlight=False, soft_wrap=True)
