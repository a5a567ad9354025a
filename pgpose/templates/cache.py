"""Derived data cached next to a record (``<record>/cache/``), keyed by a config hash.

Records are immutable and checksummed; what online components derive from them after the build
(lazily rendered templates, template descriptors) lives under ``<record>/cache/``, which is not
checksummed. Files are written atomically, so concurrent readers see a whole file or none.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from pgpose.record.atomic import atomic_write_bytes

CACHE_DIR = "cache"


def cache_key(payload: Any) -> str:
    """A short stable hash of a JSON-serialisable ``payload``."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:12]


def cache_path(record: Any, stem: str, payload: Any) -> Path:
    """``<record>/cache/<stem>-<hash(payload)>.npz``."""
    return Path(record.path) / CACHE_DIR / f"{stem}-{cache_key(payload)}.npz"


def load_cached(path: Path) -> dict[str, np.ndarray] | None:
    """The arrays of a cached ``.npz``, or None when absent or unreadable (then it is rebuilt)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError):
        return None


def save_cached(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``arrays`` to ``path`` atomically as an uncompressed ``.npz``."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())
