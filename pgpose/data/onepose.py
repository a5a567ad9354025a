"""Reader of OnePose-layout datasets (the layout is described in :mod:`pgpose.data.layout`).

Text files (K, poses, projected boxes) are read eagerly because they are tiny; pixels are read
lazily: each :class:`~pgpose.types.Frame` only holds the paths of its colour image, mask and full
frame.
"""

from __future__ import annotations

import fnmatch
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pgpose.config import cfg_field
from pgpose.data import layout
from pgpose.data.files import image_size
from pgpose.errors import DataError, ShapeError
from pgpose.registry import register
from pgpose.types import Frame, ObjectData, Sequence, check_K, check_pose

log = logging.getLogger(__name__)


def find_objects(root: str | Path) -> list[Path]:
    """Object folders under ``root``, sorted by name (hidden folders skipped).

    Args:
        root: a folder holding several object folders, or one object folder itself.

    Returns:
        The object folders.

    Raises:
        DataError: ``root`` does not exist or holds no object folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise DataError(root, "dataset folder not found")
    if layout.is_object_dir(root):
        return [root]
    # hidden folders (a ``.name.tmp`` left by an interrupted writer) are not objects
    found = sorted(p for p in root.iterdir() if not p.name.startswith(".") and layout.is_object_dir(p))
    if not found:
        raise DataError(
            root,
            "no object folder found; expected '<id>-<name>-<category>/' folders holding "
            f"{layout.BOX_FILE} and '<name>-<k>/' sequences",
        )
    return found


def read_symmetric(obj_dir: Path) -> bool:
    """The ``symmetric`` flag of ``meta.json`` (False when the file is absent).

    Raises:
        DataError: the file is not a JSON object or its ``symmetric`` value is not a boolean.
    """
    path = obj_dir / layout.META_FILE
    if not path.is_file():
        return False
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataError(path, f"not valid JSON ({e}); expected {{\"symmetric\": true|false}}") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("symmetric", False), bool):
        raise DataError(path, 'expected a JSON object like {"symmetric": true}')
    return bool(meta.get("symmetric", False))


def model_path(obj_dir: Path) -> Path | None:
    """The evaluation model of an object folder (``model_eval.ply`` before ``model.ply``), or None."""
    for name in layout.MODEL_FILES:
        if (obj_dir / name).is_file():
            return obj_dir / name
    return None


def points_diameter(points: np.ndarray) -> float:
    """Largest distance between two of ``points``.

    Args:
        points: (N, 3) points.

    Returns:
        The diameter (0 for fewer than two points).
    """
    from scipy.spatial import ConvexHull, QhullError
    from scipy.spatial.distance import pdist

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 2:
        return 0.0
    try:
        pts = pts[ConvexHull(pts).vertices]
    except (QhullError, ValueError):  # flat or degenerate: use all points
        pass
    return float(pdist(pts).max())


def object_diameter(obj_dir: Path, box3d: np.ndarray) -> tuple[float, str]:
    """The object's diameter and where it came from.

    Args:
        obj_dir: the object folder.
        box3d: (8, 3) box corners, the fallback source (box diagonal).

    Returns:
        ``(diameter, source)`` with source ``"diameter.txt"``, the model's file name or ``"box"``.

    Raises:
        DataError: ``diameter.txt`` exists but does not hold one positive number, or the model
            cannot be read.
    """
    path = obj_dir / layout.DIAMETER_FILE
    if path.is_file():
        try:
            d = float(path.read_text().split()[0])
        except (ValueError, IndexError):
            raise DataError(path, "expected one positive number (metres)") from None
        if not np.isfinite(d) or d <= 0:
            raise DataError(path, f"expected one positive number (metres), got {d}")
        return d, layout.DIAMETER_FILE
    mp = model_path(obj_dir)
    if mp is not None:
        import trimesh

        try:
            geom = trimesh.load(mp, process=False)
        except Exception as e:  # noqa: BLE001 - trimesh raises many types on bad files
            raise DataError(mp, f"cannot read the model ({type(e).__name__}: {e})") from None
        verts = np.asarray(getattr(geom, "vertices", np.zeros((0, 3))))
        if len(verts) >= 2:
            return points_diameter(verts), mp.name
    return float(np.linalg.norm(box3d.max(0) - box3d.min(0))), "box"


def checked_K(K: np.ndarray, path: Path) -> np.ndarray:
    """:func:`~pgpose.types.check_K` raising a :class:`DataError` that names ``path``."""
    try:
        return check_K(K, "K")
    except ShapeError as e:
        raise DataError(path, str(e)) from None


def checked_pose(T: np.ndarray, path: Path) -> np.ndarray:
    """:func:`~pgpose.types.check_pose` raising a :class:`DataError` that names ``path``."""
    try:
        return check_pose(T, "pose")
    except ShapeError as e:
        raise DataError(path, str(e)) from None


def read_sequence(seq_dir: Path) -> Sequence:
    """Read one sequence folder.

    Frames are the indices of ``color/``; each needs ``intrin_ba/{i}.txt``; ``poses_ba``,
    ``reproj_box``, ``mask`` and ``color_full`` are used where present. Names may be
    zero-padded (``0001.png`` with ``0001.txt`` or ``1.txt``).

    Returns:
        The sequence with frames sorted by index.

    Raises:
        DataError: a frame lacks its K, a matrix has the wrong shape, a pose or K is invalid,
            or two files of a folder are the same frame (``1.png`` and ``01.png``).
    """
    colors = layout.frame_files(seq_dir / layout.COLOR_DIR, layout.IMAGE_SUFFIXES)
    if not colors:
        raise DataError(seq_dir / layout.COLOR_DIR, "no frames found; expected images named {i}.png")
    masks = layout.frame_files(seq_dir / layout.MASK_DIR, layout.IMAGE_SUFFIXES)
    fulls = layout.frame_files(seq_dir / layout.FULL_DIR, layout.IMAGE_SUFFIXES)
    texts = {d: layout.frame_files(seq_dir / d, (".txt",)) for d in (layout.INTRIN_DIR, layout.POSES_DIR,
                                                                      layout.REPROJ_DIR)}
    frames = []
    for i, color in colors.items():
        k_path, pose_path, box_path = (layout.frame_file(texts[d], seq_dir / d, i)
                                       for d in (layout.INTRIN_DIR, layout.POSES_DIR, layout.REPROJ_DIR))
        K = checked_K(layout.load_matrix(k_path, (3, 3)), k_path)
        T = checked_pose(layout.load_matrix(pose_path, (4, 4)), pose_path) if pose_path.is_file() else None
        box = layout.load_matrix(box_path, (8, 2)) if box_path.is_file() else None
        frames.append(Frame(i, color, K, T, masks.get(i), fulls.get(i), box))
    full_K = full_size = None
    intr = seq_dir / layout.INTRINSICS_FILE
    if intr.is_file():
        full_K = checked_K(layout.parse_intrinsics(intr), intr)
    if fulls:
        full_size = image_size(next(iter(fulls.values())))
    return Sequence(seq_dir.name, seq_dir, frames, full_K, full_size)


def folder_object_name(folder: Path) -> str:
    """The object name an object folder stands for (``0002-bottle-bottle`` -> ``bottle``),
    from its name alone (nothing is read), else the folder's name."""
    parsed = layout.parse_object_name(Path(folder).name)
    return parsed.name if parsed is not None else Path(folder).name


def read_object(path: str | Path) -> ObjectData:
    """Read one object folder ``<id>-<name>-<category>/``.

    Args:
        path: the object folder.

    Returns:
        The object with its sequences; images are not loaded. The diameter comes from
        ``diameter.txt``, else from the model, else from the box diagonal (logged at INFO).

    Raises:
        DataError: the folder name does not match, ``box3d_corners.txt`` is missing or not 8x3,
            or a sequence is malformed.
    """
    path = Path(path)
    name = layout.parse_object_name(path.name)
    if name is None:
        raise DataError(path, "object folder name must look like '<id>-<name>-<category>', e.g. 0801-cat-toy")
    box3d = layout.load_matrix(path / layout.BOX_FILE, (8, 3))
    diameter, source = object_diameter(path, box3d)
    log.info("%s: diameter %.4f m from %s", path.name, diameter, source)
    sequences = [read_sequence(p) for p in layout.sequence_dirs(path)]
    if not sequences:
        raise DataError(path, f"no sequence folders found; expected '{name.name}-1/' with color/ and intrin_ba/")
    return ObjectData(
        object_id=name.object_id,
        name=name.name,
        category=name.category,
        path=path,
        box3d=box3d,
        diameter=diameter,
        symmetric=read_symmetric(path),
        model_path=model_path(path),
        sequences=sequences,
    )


def read_dataset(root: str | Path, pattern: str = "*") -> list[ObjectData]:
    """Read every object folder under ``root`` whose folder name matches ``pattern``.

    Args:
        root: a dataset root or one object folder (see :func:`find_objects`).
        pattern: shell-style pattern on object folder names, e.g. ``"08*"``.

    Returns:
        The objects, sorted by folder name.

    Raises:
        DataError: no object matches, or an object is malformed.
    """
    dirs = [p for p in find_objects(root) if fnmatch.fnmatchcase(p.name, pattern)]
    if not dirs:
        raise DataError(Path(root), f"no object folder matches {pattern!r}")
    return [read_object(p) for p in dirs]


@dataclass
class OnePoseDatasetConfig:
    """Configuration of the ``onepose`` dataset reader."""

    root: str = cfg_field("", "dataset root (a folder of object folders) or one object folder")
    pattern: str = cfg_field("*", "shell-style pattern selecting object folders, e.g. '08*'")


@register("dataset", "onepose", config=OnePoseDatasetConfig)
class OnePoseDataset:
    """OnePose layout: <id>-<name>-<category>/ objects with <name>-<k>/ sequences."""

    def __init__(self, cfg: OnePoseDatasetConfig | None = None) -> None:
        self.cfg = cfg or OnePoseDatasetConfig()

    def load(self, root: str | Path | None = None) -> list[ObjectData]:
        """Read the objects under ``root`` (default: the configured root).

        Raises:
            DataError: no root given or configured, or the data is malformed.
        """
        root = root if root is not None else self.cfg.root
        if not str(root):
            raise DataError(Path("."), "no dataset root given (set dataset.root or pass a path)")
        return read_dataset(root, self.cfg.pattern)
