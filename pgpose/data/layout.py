"""Names and small text formats of the OnePose dataset layout.

A OnePose-layout dataset root holds object folders ``<id>-<name>-<category>/`` (for example
``0801-cat-toy``)::

    0801-cat-toy/
      box3d_corners.txt        # (8, 3) box corners in the object frame, metres
      model_eval.ply | model.ply   # optional evaluation model (mesh or point cloud)
      diameter.txt             # optional object diameter, metres
      meta.json                # optional pgpose extension: {"symmetric": true|false}
      cat-1/                   # the reference sequence
        color/{i}.png          # crops (512 x 512 by default)
        intrin_ba/{i}.txt      # (3, 3) K of the crop
        poses_ba/{i}.txt       # (4, 4) T_cam_obj
        reproj_box/{i}.txt     # (8, 2) box corners projected with the crop K
        intrinsics.txt         # "fx: v", "fy: v", "cx: v", "cy: v" of the full camera frame
        color_full/{i}.png     # optional: the full frame the crop was cut from
        mask/{i}.png           # optional pgpose extension: uint8 0/255 visible-object mask
      cat-2/, cat-3/, ...      # test sequences, same layout

``meta.json`` is our extension: ``{"symmetric": bool}`` says whether the object has a rotational
symmetry, so that evaluation uses ADD-S instead of ADD. Objects without it are asymmetric.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pgpose.errors import DataError

BOX_FILE = "box3d_corners.txt"
DIAMETER_FILE = "diameter.txt"
META_FILE = "meta.json"
MODEL_FILES = ("model_eval.ply", "model.ply")
INTRINSICS_FILE = "intrinsics.txt"
COLOR_DIR = "color"
INTRIN_DIR = "intrin_ba"
POSES_DIR = "poses_ba"
REPROJ_DIR = "reproj_box"
FULL_DIR = "color_full"
MASK_DIR = "mask"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")

_OBJECT_RE = re.compile(r"^(?P<id>[^-]+)-(?P<name>[^-]+)-(?P<category>.+)$")
_SEQUENCE_RE = re.compile(r"^(?P<name>.+)-(?P<number>\d+)$")


@dataclass(frozen=True)
class ObjectName:
    """The parts of an object folder name ``<id>-<name>-<category>``."""

    object_id: str
    name: str
    category: str

    @property
    def folder(self) -> str:
        """The folder name, e.g. ``0801-cat-toy``."""
        return f"{self.object_id}-{self.name}-{self.category}"


def parse_object_name(folder: str) -> ObjectName | None:
    """Split an object folder name into id, name and category, or None when it does not match."""
    m = _OBJECT_RE.match(folder)
    return None if m is None else ObjectName(m["id"], m["name"], m["category"])


def parse_sequence_name(folder: str) -> tuple[str, int] | None:
    """Split a sequence folder name ``<name>-<k>`` into ``(name, k)``, or None."""
    m = _SEQUENCE_RE.match(folder)
    return None if m is None else (m["name"], int(m["number"]))


def is_object_dir(path: Path) -> bool:
    """Whether ``path`` looks like an object folder (has a box file or a sequence folder)."""
    if not path.is_dir() or parse_object_name(path.name) is None:
        return False
    return (path / BOX_FILE).is_file() or bool(sequence_dirs(path))


def sequence_dirs(obj_dir: Path) -> list[Path]:
    """Sequence folders of an object folder, sorted by sequence number."""
    found = []
    for p in obj_dir.iterdir() if obj_dir.is_dir() else []:
        parsed = parse_sequence_name(p.name)
        if parsed is not None and p.is_dir() and ((p / COLOR_DIR).is_dir() or (p / POSES_DIR).is_dir()):
            found.append((parsed[1], p.name, p))
    return [p for _, _, p in sorted(found)]


def frame_files(folder: Path, suffixes: tuple[str, ...], problems: list[DataError] | None = None) -> dict[int, Path]:
    """Files ``{i}<suffix>`` of a folder keyed by their integer index (other names are ignored).

    Zero-padded names (``0001.png``) count as their index. Two files of one index (``1.png``
    and ``01.png``, or ``1.png`` and ``1.jpg``) are an error: raised, or, with ``problems``
    given, appended to it and the first name in sort order kept.

    Raises:
        DataError: two files have the same index and ``problems`` is None.
    """
    out: dict[int, Path] = {}
    if not folder.is_dir():
        return out
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() in suffixes and p.stem.isdigit():
            i = int(p.stem)
            if i in out:
                err = DataError(folder, f"{out[i].name} and {p.name} are both frame {i}; keep one of them")
                if problems is None:
                    raise err
                problems.append(err)
                continue
            out[i] = p
    return dict(sorted(out.items()))


def frame_file(files: dict[int, Path], folder: Path, index: int, suffix: str = ".txt") -> Path:
    """The file of frame ``index`` among ``files`` (from :func:`frame_files`), else the path it
    would have unpadded (``folder/{index}{suffix}``), which the caller reports as missing."""
    return files.get(index, folder / f"{index}{suffix}")


def parse_intrinsics(path: Path) -> np.ndarray:
    """Read ``intrinsics.txt`` (lines ``fx: v``, ``fy: v``, ``cx: v``, ``cy: v``) into K.

    Returns:
        (3, 3) float64 intrinsic matrix.

    Raises:
        DataError: the file is missing, a key is missing or repeated, or a value is not a number.
    """
    if not path.is_file():
        raise DataError(path, "intrinsics file not found")
    values: dict[str, float] = {}
    for lineno, raw in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        key, sep, val = line.partition(":")
        key = key.strip()
        if not sep or key not in ("fx", "fy", "cx", "cy") or key in values:
            raise DataError(path, f"line {lineno} {raw!r}: expected one of 'fx: v', 'fy: v', 'cx: v', 'cy: v' once each")
        try:
            values[key] = float(val)
        except ValueError:
            raise DataError(path, f"line {lineno} {raw!r}: {key} is not a number") from None
    missing = [k for k in ("fx", "fy", "cx", "cy") if k not in values]
    if missing:
        raise DataError(path, f"missing {', '.join(missing)}; expected lines 'fx: v', 'fy: v', 'cx: v', 'cy: v'")
    return np.array([[values["fx"], 0.0, values["cx"]], [0.0, values["fy"], values["cy"]], [0.0, 0.0, 1.0]])


def format_intrinsics(K: np.ndarray) -> str:
    """The ``intrinsics.txt`` text of a (3, 3) K (skew is not representable and must be 0)."""
    return f"fx: {K[0, 0]:.10g}\nfy: {K[1, 1]:.10g}\ncx: {K[0, 2]:.10g}\ncy: {K[1, 2]:.10g}\n"


def load_matrix(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """Read a whitespace-separated text matrix and check its shape.

    Returns:
        float64 array of ``shape``.

    Raises:
        DataError: the file is missing, not numeric, or has another shape.
    """
    if not path.is_file():
        raise DataError(path, f"file not found (expected a {shape[0]}x{shape[1]} text matrix)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            arr = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as e:
        raise DataError(path, f"not a numeric text matrix ({e}); expected {shape[0]}x{shape[1]}") from None
    if arr.size == 0:
        raise DataError(path, f"the file is empty; expected a {shape[0]}x{shape[1]} text matrix")
    if arr.shape != shape:
        raise DataError(path, f"expected a {shape[0]}x{shape[1]} matrix, got {arr.shape[0]}x{arr.shape[1]}")
    return arr
