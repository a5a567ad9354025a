"""Writer of OnePose-layout datasets (the layout is described in :mod:`pgpose.data.layout`).

Every file is written atomically (temporary file + rename) with deterministic formatting, so
the same arrays always produce byte-identical files.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pgpose.data import layout
from pgpose.data.files import format_matrix, write_bytes_atomic, write_png, write_text_atomic
from pgpose.errors import ShapeError
from pgpose.types import check_K, check_pose


def _check_shape(name: str, arr: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(arr)
    if arr.shape != shape:
        raise ShapeError(f"{name}: expected shape {shape}, got {arr.shape}")
    return arr


def write_frame(
    seq_dir: str | Path,
    index: int,
    image: np.ndarray,
    K: np.ndarray,
    T_cam_obj: np.ndarray,
    reproj_box: np.ndarray,
    mask: np.ndarray | None = None,
    full_image: np.ndarray | None = None,
) -> None:
    """Write one frame of a sequence.

    Args:
        seq_dir: the sequence folder (``<name>-<k>/``); sub-folders are created.
        index: the frame index ``i`` (file stem).
        image: (H, W, 3) uint8 RGB crop, written to ``color/{i}.png``.
        K: (3, 3) intrinsics of the crop (``intrin_ba/{i}.txt``).
        T_cam_obj: (4, 4) object-to-camera pose (``poses_ba/{i}.txt``).
        reproj_box: (8, 2) box corners projected into the crop (``reproj_box/{i}.txt``).
        mask: optional (H, W) bool or uint8 visible-object mask (``mask/{i}.png``, 0/255).
        full_image: optional (H', W', 3) uint8 full camera frame (``color_full/{i}.png``).

    Raises:
        ShapeError: an array has the wrong shape, or K/pose is invalid.
    """
    seq_dir = Path(seq_dir)
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ShapeError(f"write_frame: image must be (H, W, 3), got {image.shape}")
    K = check_K(K, "write_frame K")
    T = check_pose(T_cam_obj, "write_frame T_cam_obj")
    box = _check_shape("write_frame reproj_box", reproj_box, (8, 2))
    write_png(seq_dir / layout.COLOR_DIR / f"{index}.png", image)
    write_text_atomic(seq_dir / layout.INTRIN_DIR / f"{index}.txt", format_matrix(K))
    write_text_atomic(seq_dir / layout.POSES_DIR / f"{index}.txt", format_matrix(T))
    write_text_atomic(seq_dir / layout.REPROJ_DIR / f"{index}.txt", format_matrix(box))
    if mask is not None:
        mask = _check_shape("write_frame mask", mask, image.shape[:2])
        write_png(seq_dir / layout.MASK_DIR / f"{index}.png", np.where(mask > 0, 255, 0).astype(np.uint8))
    if full_image is not None:
        full_image = np.asarray(full_image)
        if full_image.ndim != 3 or full_image.shape[2] != 3:
            raise ShapeError(f"write_frame: full_image must be (H, W, 3), got {full_image.shape}")
        write_png(seq_dir / layout.FULL_DIR / f"{index}.png", full_image)


def write_intrinsics(seq_dir: str | Path, K_full: np.ndarray) -> None:
    """Write ``intrinsics.txt`` of a sequence: the (3, 3) K of its full camera frames.

    Raises:
        ShapeError: K is invalid or has a non-zero skew (not representable in the file).
    """
    K = check_K(K_full, "write_intrinsics K")
    if K[0, 1] != 0 or K[1, 0] != 0:
        raise ShapeError(f"write_intrinsics: intrinsics.txt cannot store skew, got K[0,1]={K[0, 1]:g}")
    write_text_atomic(Path(seq_dir) / layout.INTRINSICS_FILE, layout.format_intrinsics(K))


def write_object_files(
    obj_dir: str | Path,
    box3d: np.ndarray,
    diameter: float | None = None,
    model_ply: bytes | None = None,
) -> None:
    """Write the per-object files of an object folder.

    Args:
        obj_dir: the object folder ``<id>-<name>-<category>/`` (created).
        box3d: (8, 3) box corners in the object frame, metres (``box3d_corners.txt``).
        diameter: optional diameter in metres (``diameter.txt``).
        model_ply: optional PLY file content (``model_eval.ply``).

    Raises:
        ShapeError: ``box3d`` is not (8, 3) or the diameter is not positive.
    """
    obj_dir = Path(obj_dir)
    box = _check_shape("write_object_files box3d", box3d, (8, 3))
    write_text_atomic(obj_dir / layout.BOX_FILE, format_matrix(box))
    if diameter is not None:
        if not diameter > 0:
            raise ShapeError(f"write_object_files: diameter must be positive, got {diameter}")
        write_text_atomic(obj_dir / layout.DIAMETER_FILE, f"{diameter:.10g}\n")
    if model_ply is not None:
        write_bytes_atomic(obj_dir / layout.MODEL_FILES[0], model_ply)


def write_object_meta(obj_dir: str | Path, symmetric: bool) -> None:
    """Write ``meta.json`` (pgpose extension) with the object's symmetry flag."""
    write_text_atomic(Path(obj_dir) / layout.META_FILE, json.dumps({"symmetric": bool(symmetric)}, indent=2) + "\n")
