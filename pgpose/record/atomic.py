"""Crash-safe file and directory writes: write to a temporary sibling, fsync, rename.

A directory is published with :func:`atomic_dir`: its contents are written into a hidden sibling
``.<name>.tmp-<pid>-<random>``, every file and the folder are fsynced, and the folder is renamed
into place. Readers therefore see either the old directory or the complete new one. Replacing an
existing directory takes two renames (old aside to ``.<name>.old-...``, new into place); a crash
between them leaves the old copy beside the destination, never a half-written one. Hidden
temporary folders of dead processes are removed by :func:`clean_stale`.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

_TMP_TAG = ".tmp-"
_OLD_TAG = ".old-"


def fsync_dir(path: str | Path) -> None:
    """fsync a directory so that renames inside it are durable (no-op where unsupported)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_tree(path: str | Path) -> None:
    """fsync every file and folder under ``path`` (the folder itself included)."""
    root = Path(path)
    for dirpath, _dirnames, filenames in os.walk(root):
        for name in filenames:
            with open(os.path.join(dirpath, name), "rb") as f:
                os.fsync(f.fileno())
        fsync_dir(dirpath)


#: The process's umask (read once: os.umask can only be read by setting it), so atomically
#: written files get the permissions a plain ``open()`` would give them.
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def _temp_name(dest: Path, tag: str) -> Path:
    return dest.parent / f".{dest.name}{tag}{os.getpid()}-{secrets.token_hex(4)}"


@contextlib.contextmanager
def atomic_dir(dest: str | Path, *, overwrite: bool = True) -> Iterator[Path]:
    """Context manager yielding a temporary folder that becomes ``dest`` on a clean exit.

    If the block raises, the temporary folder is removed and ``dest`` is untouched; if the final
    rename fails after an existing ``dest`` was moved aside, the old one is put back.

    Args:
        dest: the directory to publish.
        overwrite: replace an existing ``dest``; when False an existing one raises
            :class:`FileExistsError` at commit time.

    Yields:
        The temporary folder to fill.
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(dest, _TMP_TAG)
    tmp.mkdir()
    try:
        yield tmp
        fsync_tree(tmp)
        if dest.exists():
            if not overwrite:
                raise FileExistsError(f"{dest} already exists")
            old = _temp_name(dest, _OLD_TAG)
            os.replace(dest, old)
            try:
                os.replace(tmp, dest)
            except BaseException:
                if not dest.exists():
                    os.replace(old, dest)  # put the old one back rather than leave nothing under dest
                raise
            fsync_dir(dest.parent)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, dest)
            fsync_dir(dest.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a fsynced temporary sibling and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}{_TMP_TAG}{os.getpid()}-", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp's 0600 would leave results readable by their owner only
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """UTF-8 variant of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def is_temporary(path: str | Path) -> bool:
    """Whether ``path`` is a temporary or set-aside entry made by this module."""
    name = Path(path).name
    return name.startswith(".") and (_TMP_TAG in name or _OLD_TAG in name)


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid runs on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(folder: str | Path, max_age_s: float = 24 * 3600.0) -> list[Path]:
    """Remove temporary entries in ``folder`` left by crashed writers.

    An entry is stale when the process that made it (the pid in its name) no longer runs, or
    when it is older than ``max_age_s`` (pids can be reused, and other hosts may share a store).
    A stale set-aside copy (``.<name>.old-...``) whose destination is missing -- a crash between
    the two renames of a replacement -- is renamed back into place instead of being removed.

    Returns:
        The removed (or restored) paths.
    """
    folder = Path(folder)
    removed = []
    if not folder.is_dir():
        return removed
    now = time.time()
    for entry in folder.iterdir():
        if not is_temporary(entry):
            continue
        tag = _TMP_TAG if _TMP_TAG in entry.name else _OLD_TAG
        pid_text = entry.name.rsplit(tag, 1)[1].split("-", 1)[0]
        dead = pid_text.isdigit() and not pid_alive(int(pid_text))
        try:
            old = now - entry.lstat().st_mtime > max_age_s
        except OSError:
            continue
        if dead or old:
            if tag == _OLD_TAG:
                original = folder / entry.name[1:].rsplit(tag, 1)[0]
                if not original.exists():
                    os.replace(entry, original)
                    removed.append(entry)
                    continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    entry.unlink()
            removed.append(entry)
    return removed
