"""The object record: everything ``pgpose build`` makes for one object, in one folder.

Layout (format version :data:`FORMAT_VERSION`)::

    <record>/
      meta.json        # RecordMeta: versions, variant, seed, camera, box, timings, checksums
      gaussians.ply    # the Gaussians, standard 3DGS PLY layout (splat viewers open it)
      points.ply       # the dense object point cloud (optional)
      planes.json      # detected planes (optional: planar GS only)
      ...              # extras added by later stages: .npz / .npy / .pt / .json / files / folders

The folder is written atomically (:func:`pgpose.record.atomic.atomic_dir`), so a crashed build
never leaves a partial record. ``meta.json`` lists the sha256 of every other file; loading
verifies them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import io
import json
import re
import shutil
from dataclasses import dataclass, field
from datetime import datetime, timezone
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from pgpose.errors import NewerFormatError, RecordError
from pgpose.record.atomic import atomic_dir
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.planes import PlaneSet
from pgpose.representations.ply import (
    read_gaussians_ply,
    read_points_ply,
    write_gaussians_ply,
    write_points_ply,
)
from pgpose.representations.pointcloud import PointCloud

#: Record format written by this version of pgpose.
FORMAT_VERSION = 1

META_FILE = "meta.json"
GAUSSIANS_FILE = "gaussians.ply"
POINTS_FILE = "points.ply"
PLANES_FILE = "planes.json"
RESERVED = {META_FILE, GAUSSIANS_FILE, POINTS_FILE, PLANES_FILE}

_NAME_PART = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")


def pgpose_version() -> str:
    """The installed pgpose version, or ``"0+unknown"`` when not installed."""
    try:
        return importlib.metadata.version("pgpose")
    except importlib.metadata.PackageNotFoundError:
        return "0+unknown"


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


@dataclass
class RecordMeta:
    """The content of ``meta.json``.

    Attributes:
        object_name: the object's name (store key).
        variant: the resolved variant (``ResolvedVariant.to_dict()``).
        seed: the build's random seed.
        source: path of the data the record was built from.
        intrinsics: (3, 3) intrinsics of the reference images, or None.
        box3d: (8, 3) object box corners in the object frame (metres), or None.
        diameter: object diameter in metres.
        symmetric: whether ADD-S applies.
        key: the representation key the record is stored under (may be empty).
        timings: seconds per build stage.
        info: free-form JSON-serialisable facts added by build stages.
        checksums: sha256 per file (relative POSIX path), filled in by :func:`write_record`.
        created: ISO-8601 UTC creation time, filled in by :func:`write_record`.
        pgpose_version: version that wrote the record, filled in by :func:`write_record`.
        format_version: record format, :data:`FORMAT_VERSION` when written.
    """

    object_name: str
    variant: dict[str, Any]
    seed: int
    source: str
    intrinsics: np.ndarray | None
    box3d: np.ndarray | None
    diameter: float
    symmetric: bool = False
    key: str = ""
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    checksums: dict[str, str] = field(default_factory=dict)
    created: str = ""
    pgpose_version: str = ""
    format_version: int = FORMAT_VERSION

    #: Fields every ``meta.json`` must have (the rest have defaults).
    REQUIRED = ("format_version", "object_name", "variant", "seed", "source", "intrinsics", "box3d", "diameter",
                "symmetric", "timings", "checksums", "created", "pgpose_version")

    def __post_init__(self) -> None:
        if self.intrinsics is not None:
            self.intrinsics = np.asarray(self.intrinsics, dtype=np.float64).reshape(3, 3)
        if self.box3d is not None:
            self.box3d = np.asarray(self.box3d, dtype=np.float64).reshape(8, 3)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (arrays as nested lists)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for k in ("intrinsics", "box3d"):
            if out[k] is not None:
                out[k] = out[k].tolist()
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], path: str | Path = META_FILE) -> RecordMeta:
        """Parse a ``meta.json`` dict, checking the format version first, then the fields.

        Raises:
            RecordError: newer format version, missing fields or badly typed values.
        """
        if not isinstance(data, dict):
            raise RecordError(path, "meta.json must hold a JSON object")
        version = data.get("format_version")
        if not isinstance(version, int) or isinstance(version, bool):
            raise RecordError(path, f"missing or non-integer field 'format_version' (expected {FORMAT_VERSION})")
        if version > FORMAT_VERSION:
            raise NewerFormatError(
                path, f"record format {version} is newer than this pgpose supports ({FORMAT_VERSION}); upgrade pgpose"
            )
        missing = [k for k in cls.REQUIRED if k not in data]
        if missing:
            raise RecordError(path, f"missing field(s) {missing} in meta.json")
        for k, types in _FIELD_TYPES.items():
            v = data.get(k)
            if k in data and not (isinstance(v, types) and not (isinstance(v, bool) and bool not in types)):
                expected = " or ".join("null" if t is type(None) else t.__name__ for t in types)
                raise RecordError(path, f"meta.json field {k!r} must be {expected}, got {v!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        try:
            return cls(**{k: v for k, v in data.items() if k in known})
        except (TypeError, ValueError) as e:
            raise RecordError(path, f"bad value in meta.json: {e}") from None


#: JSON types of meta.json's fields (checked on reading, so a hand-edited or damaged file is a
#: clear error, not a crash later); ``intrinsics`` and ``box3d`` are checked by their shapes.
_FIELD_TYPES: dict[str, tuple[type, ...]] = {
    "object_name": (str,), "variant": (dict,), "seed": (int,), "source": (str,), "diameter": (int, float),
    "symmetric": (bool,), "key": (str,), "timings": (dict,), "info": (dict,), "checksums": (dict,),
    "created": (str,), "pgpose_version": (str,), "intrinsics": (list, type(None)), "box3d": (list, type(None)),
}


def _check_name(name: str, where: Path) -> None:
    parts = name.split("/")
    if not name or not all(_NAME_PART.match(p) for p in parts):
        raise RecordError(where, f"extra name {name!r} is not a safe relative path (letters, digits, '._+-', '/')")
    if name in RESERVED:
        raise RecordError(where, f"extra name {name!r} is reserved for the record's own files {sorted(RESERVED)}")


def _write_extra(folder: Path, name: str, value: Any) -> None:
    """Store one extra by the suffix of ``name`` (see :func:`write_record`)."""
    dest = folder / name
    dest.parent.mkdir(parents=True, exist_ok=True)
    suffix = dest.suffix
    if isinstance(value, Path):
        if value.is_dir():
            shutil.copytree(value, dest)
        elif value.is_file():
            shutil.copy2(value, dest)
        else:
            raise RecordError(value, f"file for record extra {name!r} not found")
    elif suffix == ".npz":
        if not isinstance(value, dict):
            raise RecordError(dest, f"extra {name!r}: a .npz extra needs a mapping of arrays, got {type(value).__name__}")
        arrays = {k: v.detach().cpu().numpy() if hasattr(v, "detach") else np.asarray(v) for k, v in value.items()}
        np.savez(dest, **arrays)
    elif suffix == ".npy":
        np.save(dest, value.detach().cpu().numpy() if hasattr(value, "detach") else np.asarray(value), allow_pickle=False)
    elif suffix == ".pt":
        import torch

        buf = io.BytesIO()
        torch.save(value, buf)
        dest.write_bytes(buf.getvalue())
    elif suffix == ".json":
        dest.write_text(json.dumps(value, indent=2, sort_keys=True))
    elif isinstance(value, bytes):
        dest.write_bytes(value)
    elif isinstance(value, str):
        dest.write_text(value)
    else:
        raise RecordError(
            dest, f"extra {name!r}: cannot store a {type(value).__name__}; use a .npz/.npy/.pt/.json name, bytes, str or a Path"
        )


def write_record(
    dest: str | Path,
    meta: RecordMeta,
    gaussians: GaussianModel,
    points: PointCloud | None = None,
    planes: PlaneSet | None = None,
    extras: dict[str, Any] | None = None,
) -> ObjectRecord:
    """Write an object record atomically (replacing an existing one at ``dest``).

    Args:
        dest: the record folder.
        meta: metadata; ``checksums``, ``created``, ``pgpose_version`` and ``format_version``
            are filled in here.
        gaussians: written to ``gaussians.ply``.
        points: written to ``points.ply`` when given.
        planes: written to ``planes.json`` when given.
        extras: more files by relative name; the suffix picks the format: ``.npz`` (mapping of
            arrays/tensors), ``.npy`` (array), ``.pt`` (``torch.save``, e.g. a state dict),
            ``.json`` (JSON value); otherwise ``bytes``, ``str`` or a ``Path`` to copy (a folder
            is copied whole).

    Returns:
        The written :class:`ObjectRecord`.

    Raises:
        RecordError: an unsafe or reserved extra name, or a value that cannot be stored. Any
            error leaves no record (and no partial one) behind.
    """
    dest = Path(dest)
    extras = dict(extras or {})
    for name in extras:
        _check_name(name, dest)
    with atomic_dir(dest) as tmp:
        write_gaussians_ply(tmp / GAUSSIANS_FILE, gaussians)
        if points is not None:
            write_points_ply(tmp / POINTS_FILE, points)
        if planes is not None:
            planes.save(tmp / PLANES_FILE)
        for name, value in extras.items():
            _write_extra(tmp, name, value)
        meta = dataclasses.replace(
            meta,
            checksums={p.relative_to(tmp).as_posix(): sha256_file(p) for p in sorted(tmp.rglob("*")) if p.is_file()},
            created=datetime.now(timezone.utc).isoformat(timespec="microseconds"),
            pgpose_version=pgpose_version(),
            format_version=FORMAT_VERSION,
        )
        (tmp / META_FILE).write_text(json.dumps(meta.to_dict(), indent=2, sort_keys=True))
    return ObjectRecord(dest, meta)


def read_meta(path: str | Path) -> RecordMeta:
    """Read and validate ``meta.json`` of the record folder ``path`` (no checksum check).

    Raises:
        RecordError: missing folder or meta.json, unreadable or invalid JSON, newer format, missing fields.
    """
    path = Path(path)
    if not path.is_dir():
        raise RecordError(path, "object record folder not found")
    meta_path = path / META_FILE
    if not meta_path.is_file():
        raise RecordError(path, f"no {META_FILE}: not an object record (or an interrupted write)")
    try:
        data = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RecordError(meta_path, f"not valid JSON ({e})") from None
    except OSError as e:
        raise RecordError(meta_path, f"cannot be read ({e.strerror or e})") from None
    return RecordMeta.from_dict(data, meta_path)


def verify_record(path: str | Path, meta: RecordMeta) -> None:
    """Check every file listed in ``meta.checksums``.

    Raises:
        RecordError: ``gaussians.ply`` is not listed, or a listed file is missing or its sha256
            differs (corrupt or modified).
    """
    path = Path(path)
    if GAUSSIANS_FILE not in meta.checksums:
        raise RecordError(path / META_FILE, f"checksums do not list {GAUSSIANS_FILE}; the record is incomplete")
    for rel, digest in sorted(meta.checksums.items()):
        f = path / rel
        if not f.is_file():
            raise RecordError(f, "file listed in meta.json is missing; the record is incomplete")
        actual = sha256_file(f)
        if actual != digest:
            raise RecordError(f, f"checksum mismatch: the file is corrupt or was modified (sha256 {actual[:12]}..., expected {digest[:12]}...)")


def load_record(path: str | Path, verify: bool = True) -> ObjectRecord:
    """Open an object record; its files are read lazily.

    Args:
        path: the record folder.
        verify: check the sha256 of every file now.

    Raises:
        RecordError: see :func:`read_meta` and :func:`verify_record`.
    """
    meta = read_meta(path)
    if verify:
        verify_record(path, meta)
    return ObjectRecord(Path(path), meta)


@dataclass
class ObjectRecord:
    """An object record on disk; the heavy parts load on first access.

    Attributes:
        path: the record folder.
        meta: its metadata.
    """

    path: Path
    meta: RecordMeta
    _extras: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def object_name(self) -> str:
        """The object's name."""
        return self.meta.object_name

    @cached_property
    def gaussians(self) -> GaussianModel:
        """The Gaussians of ``gaussians.ply``."""
        return read_gaussians_ply(self.path / GAUSSIANS_FILE)

    @cached_property
    def center(self) -> np.ndarray:
        """(3,) float64 object-frame centre: the middle of the object box, else the Gaussians' mean."""
        if self.meta.box3d is not None:
            return np.asarray(self.meta.box3d, np.float64).mean(axis=0)
        return self.gaussians.means.detach().double().mean(0).numpy()

    @cached_property
    def points(self) -> PointCloud | None:
        """The point cloud of ``points.ply``, or None when the record has none."""
        f = self.path / POINTS_FILE
        return read_points_ply(f) if POINTS_FILE in self.meta.checksums else None

    @cached_property
    def planes(self) -> PlaneSet | None:
        """The planes of ``planes.json``, or None when the record has none."""
        return PlaneSet.load(self.path / PLANES_FILE) if PLANES_FILE in self.meta.checksums else None

    def extra_names(self) -> list[str]:
        """Top-level names of the extras (files or folders beyond the core files)."""
        return sorted({rel.split("/")[0] for rel in self.meta.checksums if rel not in RESERVED})

    def extra_path(self, name: str) -> Path:
        """Path of extra ``name``.

        Raises:
            RecordError: the record has no such extra (the known ones are listed).
        """
        if name not in self.meta.checksums and not any(r.startswith(name + "/") for r in self.meta.checksums):
            raise RecordError(self.path, f"record has no extra {name!r}; extras: {self.extra_names() or 'none'}")
        return self.path / name

    def extra(self, name: str) -> Any:
        """Load extra ``name`` by its suffix: ``.npz`` -> dict of arrays, ``.npy`` -> array,
        ``.pt`` -> ``torch.load(weights_only=True)`` on the CPU, ``.json`` -> value; anything
        else -> its path. Results are cached.

        Raises:
            RecordError: no such extra, or it cannot be read.
        """
        if name in self._extras:
            return self._extras[name]
        p = self.extra_path(name)
        try:
            if p.suffix == ".npz":
                with np.load(p, allow_pickle=False) as z:
                    value: Any = {k: z[k] for k in z.files}
            elif p.suffix == ".npy":
                value = np.load(p, allow_pickle=False)
            elif p.suffix == ".pt":
                import torch

                value = torch.load(p, map_location="cpu", weights_only=True)
            elif p.suffix == ".json":
                value = json.loads(p.read_text())
            else:
                value = p
        except Exception as e:  # noqa: BLE001 - any reader failure means a corrupt extra
            raise RecordError(p, f"cannot read record extra: {type(e).__name__}: {e}") from None
        self._extras[name] = value
        return value
