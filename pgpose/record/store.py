"""The record store: object records on disk, keyed by object name and representation key.

Layout::

    <root>/<object_name>/<key>/               # one ObjectRecord per representation key
    <root>/<object_name>/.checkpoints/<key>/  # resumable build state, removed on commit

The key is a short hash the caller derives from the components that shape the representation
(e.g. ``ResolvedVariant.slot_key("representation", "segmenter")``), so variants that differ only
in their online parts share one record.

The root is, in order: the ``--store DIR`` argument, the ``PGPOSE_STORE`` environment variable,
or ``platformdirs.user_cache_dir("pgpose")/records``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import re
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pgpose.errors import NewerFormatError, RecordError
from pgpose.record.atomic import atomic_write_bytes, clean_stale, is_temporary, pid_alive
from pgpose.record.record import ObjectRecord, RecordMeta, load_record, read_meta, write_record
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.planes import PlaneSet
from pgpose.representations.pointcloud import PointCloud

#: Environment variable naming the store root.
ENV_VAR = "PGPOSE_STORE"
CHECKPOINTS = ".checkpoints"

_SAFE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")


def resolve_root(store: str | Path | None = None) -> Path:
    """The store root: ``store`` if given, else ``$PGPOSE_STORE``, else the user cache folder."""
    if store is not None and str(store) != "":
        return Path(store).expanduser()
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("pgpose")) / "records"


def _check(value: str, what: str, where: Path) -> str:
    if not isinstance(value, str) or not _SAFE.match(value):
        raise RecordError(where, f"invalid {what} {value!r}: use letters, digits and '._+-', not starting with a symbol")
    return value


@dataclass
class RecordInfo:
    """One entry of :meth:`RecordStore.list`.

    Attributes:
        object_name: the object.
        key: the representation key.
        path: the record folder.
        created: ISO creation time ('' when unreadable).
        variant: the variant's name ('' when unreadable).
        error: why meta.json could not be read, or None.
        overrides: the ``--set`` overrides of the variant the record was built for.
        profile: the build profile (``quick`` / ``default``; '' when not recorded).
        seed: the build seed (None when unreadable).
        source: the data the record was built from.
        reference_frames: how many reference frames it was built from (0 when not recorded).
        size_bytes: the record folder's size on disk (its ``cache/`` included).
    """

    object_name: str
    key: str
    path: Path
    created: str = ""
    variant: str = ""
    error: str | None = None
    overrides: list[str] = dataclasses.field(default_factory=list)
    profile: str = ""
    seed: int | None = None
    source: str = ""
    reference_frames: int = 0
    size_bytes: int = 0


@dataclass
class UnfinishedBuild:
    """A build that saved checkpoints and has not committed its record (see :meth:`RecordStore.unfinished`).

    Attributes:
        object_name: the object.
        key: the representation key the record will have.
        path: the checkpoint folder.
        stages: the names of the saved checkpoints (``pgpose build`` run again resumes from them).
        modified: ISO time of the newest checkpoint.
        size_bytes: the checkpoints' size on disk.
        running_pid: the pid of the process building it now, or None when the build was
            interrupted and nothing runs it.
    """

    object_name: str
    key: str
    path: Path
    stages: list[str]
    modified: str
    size_bytes: int
    running_pid: int | None = None


def folder_size(path: Path) -> int:
    """Bytes of the regular files under ``path`` (0 when it does not exist)."""
    total = 0
    for f in path.rglob("*"):
        with contextlib.suppress(OSError):
            if f.is_file() and not f.is_symlink():
                total += f.stat().st_size
    return total


class Checkpoints:
    """Atomic stage checkpoints of one in-progress build (``torch.save`` files).

    Attributes:
        path: the checkpoint folder (created on the first save).
    """

    def __init__(self, path: Path) -> None:
        self.path = path

    def _file(self, name: str) -> Path:
        return self.path / f"{_check(name, 'checkpoint name', self.path)}.pt"

    def save_checkpoint(self, name: str, state: Any) -> Path:
        """Save ``state`` (e.g. a dict of tensors and numbers) as checkpoint ``name`` atomically."""
        import torch

        buf = io.BytesIO()
        torch.save(state, buf)
        return atomic_write_bytes(self._file(name), buf.getvalue())

    def has_checkpoint(self, name: str) -> bool:
        """Whether checkpoint ``name`` exists."""
        return self._file(name).is_file()

    def load_checkpoint(self, name: str, weights_only: bool = True) -> Any:
        """Load checkpoint ``name`` on the CPU.

        Raises:
            RecordError: it does not exist (the saved ones are listed) or cannot be read.
        """
        import torch

        f = self._file(name)
        if not f.is_file():
            raise RecordError(f, f"no checkpoint {name!r}; saved: {self.names() or 'none'}")
        try:
            return torch.load(f, map_location="cpu", weights_only=weights_only)
        except Exception as e:  # noqa: BLE001 - a damaged checkpoint is a record problem
            raise RecordError(f, f"cannot read checkpoint: {type(e).__name__}: {e}") from None

    def names(self) -> list[str]:
        """Names of the saved checkpoints."""
        if not self.path.is_dir():
            return []
        return sorted(p.stem for p in self.path.glob("*.pt") if not is_temporary(p))

    def clear(self) -> None:
        """Remove every checkpoint (and the folder)."""
        shutil.rmtree(self.path, ignore_errors=True)


class RecordStore:
    """Object records under one root folder (see the module docstring).

    Args:
        root: the ``--store`` argument; see :func:`resolve_root` for the fallbacks.
    """

    def __init__(self, root: str | Path | None = None) -> None:
        self.root = resolve_root(root)

    def __repr__(self) -> str:
        return f"RecordStore({str(self.root)!r})"

    def path_for(self, object_name: str, key: str) -> Path:
        """Folder of the record of ``object_name`` under representation ``key``."""
        _check(object_name, "object name", self.root)
        _check(key, "representation key", self.root)
        return self.root / object_name / key

    def exists(self, object_name: str, key: str) -> bool:
        """Whether a committed record exists (its meta.json is present)."""
        return (self.path_for(object_name, key) / "meta.json").is_file()

    def objects(self) -> list[str]:
        """Names of the objects with at least one record folder."""
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if p.is_dir() and _SAFE.match(p.name) and self.keys(p.name))

    def keys(self, object_name: str) -> list[str]:
        """Representation keys of the committed records of ``object_name``."""
        folder = self.root / _check(object_name, "object name", self.root)
        if not folder.is_dir():
            return []
        return sorted(p.name for p in folder.iterdir() if _SAFE.match(p.name) and (p / "meta.json").is_file())

    def list(self) -> list[RecordInfo]:
        """Every committed record, sorted by object and key; unreadable metas carry an error.

        Raises:
            RecordError: the store root is a file.
        """
        self._require_folder()
        out = []
        for obj in self.objects():
            for key in self.keys(obj):
                out.append(self._info(obj, key))
        return out

    def _info(self, obj: str, key: str) -> RecordInfo:
        path = self.root / obj / key
        size = folder_size(path)
        try:
            meta = read_meta(path)
            info = meta.info if isinstance(meta.info, dict) else {}
            overrides = meta.variant.get("overrides") or []
            return RecordInfo(obj, key, path, meta.created, str(meta.variant.get("name", "")),
                              overrides=[str(o) for o in overrides], profile=str(info.get("profile", "")),
                              seed=meta.seed, source=meta.source,
                              reference_frames=int(info.get("reference_frames", 0) or 0), size_bytes=size)
        except RecordError as e:
            return RecordInfo(obj, key, path, error=str(e), size_bytes=size)
        except (TypeError, ValueError, AttributeError) as e:  # a field of an unexpected type
            return RecordInfo(obj, key, path, error=f"{path / 'meta.json'}: unexpected content ({e})", size_bytes=size)

    def unfinished(self, object_name: str | None = None) -> list[UnfinishedBuild]:
        """Builds that left checkpoints and no committed record, sorted by object and key (only
        ``object_name``'s when given); each says whether a process is building it now
        (``running_pid``) or it was interrupted.

        Raises:
            RecordError: the store root is a file.
        """
        import datetime

        self._require_folder()
        out = []
        if not self.root.is_dir():
            return out
        for folder in sorted(p for p in self.root.iterdir() if p.is_dir() and _SAFE.match(p.name)
                             and object_name in (None, p.name)):
            ck_root = folder / CHECKPOINTS
            if not ck_root.is_dir():
                continue
            for ck in sorted(p for p in ck_root.iterdir() if p.is_dir() and _SAFE.match(p.name)):
                times = []
                stages = []
                for f in ck.glob("*.pt"):
                    with contextlib.suppress(OSError):  # a build committing meanwhile drops its files
                        if not is_temporary(f):
                            times.append(f.stat().st_mtime)
                            stages.append(f.stem)
                if not stages or self.exists(folder.name, ck.name):
                    continue
                out.append(UnfinishedBuild(folder.name, ck.name, ck, sorted(stages),
                                           datetime.datetime.fromtimestamp(max(times), datetime.timezone.utc).isoformat(),
                                           folder_size(ck), self.build_holder(folder.name, ck.name)))
        return out

    def _require_folder(self) -> None:
        """Raises RecordError where the store root exists and is not a folder."""
        if self.root.exists() and not self.root.is_dir():
            raise RecordError(self.root, "the record store is a file, not a folder; pass --store DIR "
                                         f"(or set {ENV_VAR}) to the folder records are built into")

    def load(self, object_name: str, key: str | None = None, verify: bool = True) -> ObjectRecord:
        """Open a record; with ``key=None`` the most recently created record of the object.

        Raises:
            RecordError: unknown object (known objects are listed), unknown key (the object's
                keys are listed), or an invalid record.
        """
        keys = self.keys(object_name)
        if not keys:
            if self.root.exists() and not self.root.is_dir():
                raise RecordError(self.root, "the record store is a file, not a folder; pass --store DIR "
                                             f"(or set {ENV_VAR}) to the folder records are built into")
            if not self.root.is_dir():
                raise RecordError(self.root, f"no record store here (the folder does not exist): build a record "
                                             f"first (pgpose build --data OBJ_DIR), or pass --store DIR (or set "
                                             f"{ENV_VAR}) to where records were built")
            known = self.objects()
            raise RecordError(
                self.root, f"no record of object {object_name!r}; known objects: {', '.join(known) if known else 'none'}"
            )
        if key is None:
            created = {}
            for k in keys:
                try:
                    created[k] = read_meta(self.root / object_name / k).created
                except NewerFormatError:
                    raise  # it may well be the newest: say so rather than open an older one
                except RecordError:
                    continue  # an unreadable record cannot be the most recent one
            if not created:
                return load_record(self.root / object_name / keys[0], verify)  # raises its error
            key = max(created, key=lambda k: (created[k], k))
        elif key not in keys:
            raise RecordError(self.root / object_name, f"no record with key {key!r}; keys: {', '.join(keys)}")
        return load_record(self.path_for(object_name, key), verify)

    def write(
        self,
        object_name: str,
        key: str,
        meta: RecordMeta,
        gaussians: GaussianModel,
        points: PointCloud | None = None,
        planes: PlaneSet | None = None,
        extras: dict[str, Any] | None = None,
    ) -> ObjectRecord:
        """Commit a record atomically, then drop the build's checkpoints and stale temp folders.

        ``meta.object_name`` and ``meta.key`` are set from the arguments. See
        :func:`pgpose.record.record.write_record` for the other arguments.
        """
        dest = self.path_for(object_name, key)
        clean_stale(dest.parent)
        meta = dataclasses.replace(meta, object_name=object_name, key=key)
        rec = write_record(dest, meta, gaussians, points, planes, extras)
        self._drop_checkpoints(object_name, key)
        return rec

    def remove(self, object_name: str, key: str) -> None:
        """Delete a record and its checkpoints (no error when absent)."""
        shutil.rmtree(self.path_for(object_name, key), ignore_errors=True)
        self._drop_checkpoints(object_name, key)

    def delete(self, object_name: str, key: str | None = None) -> list[str]:
        """Delete the record ``key`` of ``object_name`` (every one when None) and its checkpoints.

        The build lock of every record to delete is taken first, so nothing is deleted while a
        build runs into one of them (that is an error, and nothing is removed). The object's
        folder stays (with its lock files): a build of another key may be starting in it.

        Returns:
            the keys deleted (records and unfinished builds).

        Raises:
            RecordError: the store root is a file, an unknown object or key (the known ones are
                listed), or a build of one of the records is running.
        """
        self._require_folder()
        pending = [b.key for b in self.unfinished(object_name)]
        keys = self.keys(object_name)
        if not keys and not pending:
            known = sorted({*self.objects(), *(b.object_name for b in self.unfinished())})
            raise RecordError(self.root, f"no record of {object_name!r} here; objects: {', '.join(known) or 'none'}")
        if key is not None and key not in keys and key not in pending:
            raise RecordError(self.root / object_name, f"no record {key!r} of {object_name!r}; its records: "
                                                       f"{', '.join(sorted({*keys, *pending}))}")
        chosen = [key] if key is not None else sorted({*keys, *pending})
        hint = "nothing was removed; wait for it to finish (or stop it), then remove again"
        with contextlib.ExitStack() as locks:
            for k in chosen:
                locks.enter_context(self.build_lock(object_name, k, hint=hint))
            for k in chosen:
                self.remove(object_name, k)
        return chosen

    def _drop_checkpoints(self, object_name: str, key: str) -> None:
        """Remove the checkpoints of ``key``, and the object's checkpoint folder once it is empty."""
        ck = self.checkpoint_dir(object_name, key)
        ck.clear()
        try:
            ck.path.parent.rmdir()  # only succeeds when no other build has checkpoints there
        except OSError:
            pass

    def build_holder(self, object_name: str, key: str) -> int | None:
        """The pid of the live process building ``key`` now, or None.

        Read from the lock file, which holds the pid while the lock is held and is emptied when
        it is released; a pid left by a killed build is not a live process. The lock itself is
        not probed: a probe could make a build that starts at that moment fail as if another ran.
        """
        try:
            text = (self.root / object_name / CHECKPOINTS / f".{key}.lock").read_text().strip()
        except OSError:
            return None
        return int(text) if text.isdigit() and pid_alive(int(text)) else None

    @contextlib.contextmanager
    def build_lock(self, object_name: str, key: str,
                   hint: str = "wait for it to finish, or build into another --store") -> Iterator[None]:
        """Hold the build of ``object_name`` under ``key`` for this process.

        A second build of the same record (another terminal, a parallel job) would share its
        checkpoints and race its commit; it fails at once with the holder's pid instead. The lock
        (``fcntl.flock`` on a file beside the checkpoints) ends with the process, however it ends.

        Args:
            object_name, key: the record.
            hint: what the error tells the user to do when another process holds the lock.

        Raises:
            RecordError: another process holds the lock.
        """
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            yield
            return
        self.path_for(object_name, key)  # validates both names
        path = self.root / object_name / CHECKPOINTS / f".{key}.lock"
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "a+") as f:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                f.seek(0)
                holder = f.read().strip() or "?"
                raise RecordError(self.path_for(object_name, key), f"another build of this record is running "
                                  f"(pid {holder}); {hint}") from None
            f.seek(0)
            f.truncate()
            f.write(str(os.getpid()))
            f.flush()
            try:
                yield
            finally:
                f.seek(0)
                f.truncate()  # no pid: nothing holds it (see build_holder)
                f.flush()
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)

    def checkpoint_dir(self, object_name: str, key: str) -> Checkpoints:
        """The checkpoints of the in-progress build of ``object_name`` under ``key``."""
        self.path_for(object_name, key)  # validates both names
        return Checkpoints(self.root / object_name / CHECKPOINTS / key)
