"""Validation of OnePose-layout datasets: a per-object summary and every problem found.

Unlike the reader, which stops at the first problem, :func:`check_dataset` collects them all.
Each problem is a :class:`~pgpose.errors.DataError` naming the offending file and what was
expected there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pgpose.data import layout
from pgpose.data.files import decode_ok, image_size
from pgpose.data.onepose import checked_K, checked_pose, find_objects, object_diameter, read_symmetric
from pgpose.errors import DataError


@dataclass
class ObjectSummary:
    """One row of a :class:`CheckReport`.

    Attributes:
        object: the object folder name.
        sequences: number of sequence folders.
        frames: number of colour frames over all sequences.
        masks: frames that have a mask.
        full_frames: frames that have a full camera frame.
        symmetric: the ``meta.json`` symmetry flag (None when unreadable).
        diameter: diameter in metres (None when unknown).
        diameter_source: ``diameter.txt``, the model file name, ``box`` or ``""`` when unknown.
    """

    object: str
    sequences: int = 0
    frames: int = 0
    masks: int = 0
    full_frames: int = 0
    symmetric: bool | None = False
    diameter: float | None = None
    diameter_source: str = ""


@dataclass
class CheckReport:
    """What :func:`check_dataset` found.

    Attributes:
        root: the checked folder.
        objects: one summary per object folder.
        problems: every problem, each naming its file.
    """

    root: Path
    objects: list[ObjectSummary] = field(default_factory=list)
    problems: list[DataError] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether no problem was found."""
        return not self.problems


def check_dataset(root: str | Path, full_decode: bool = False) -> CheckReport:
    """Check a OnePose-layout dataset (or one object folder) and summarise it.

    Checked: ``box3d_corners.txt`` is 8x3; ``meta.json`` and ``diameter.txt`` are readable;
    every sequence has frames whose indices agree between ``color``, ``intrin_ba``, ``poses_ba``
    (and ``mask``, ``reproj_box``, ``color_full`` when those folders exist); each K is 3x3 with
    positive focal lengths; each pose is 4x4 with an orthonormal rotation of determinant 1; each
    projected box is 8x2; images are complete PNG/JPEG files (header and end marker, or a full
    decode with ``full_decode``) and masks have the size of their crops; ``intrinsics.txt`` is
    well formed.

    Args:
        root: a dataset root or one object folder.
        full_decode: decode every image with OpenCV instead of checking headers only.

    Returns:
        The report; ``report.ok`` is True when nothing is wrong.
    """
    root = Path(root)
    report = CheckReport(root)
    try:
        dirs = find_objects(root)
    except DataError as e:
        report.problems.append(e)
        return report
    for obj_dir in dirs:
        report.objects.append(_check_object(obj_dir, report.problems, full_decode))
    return report


def _check_object(obj_dir: Path, problems: list[DataError], full_decode: bool) -> ObjectSummary:
    row = ObjectSummary(obj_dir.name)
    box3d = None
    try:
        box3d = layout.load_matrix(obj_dir / layout.BOX_FILE, (8, 3))
    except DataError as e:
        problems.append(e)
    try:
        row.symmetric = read_symmetric(obj_dir)
    except DataError as e:
        row.symmetric = None
        problems.append(e)
    try:
        row.diameter, row.diameter_source = object_diameter(obj_dir, box3d if box3d is not None else np.zeros((8, 3)))
        if row.diameter_source == "box" and box3d is None:
            row.diameter, row.diameter_source = None, ""
    except DataError as e:
        problems.append(e)
    seqs = layout.sequence_dirs(obj_dir)
    if not seqs:
        name = layout.parse_object_name(obj_dir.name)
        problems.append(DataError(obj_dir, f"no sequence folders; expected '{name.name if name else '<name>'}-1/' with color/"))
    row.sequences = len(seqs)
    for seq in seqs:
        n, n_mask, n_full = _check_sequence(seq, problems, full_decode)
        row.frames += n
        row.masks += n_mask
        row.full_frames += n_full
    return row


def _check_sequence(seq: Path, problems: list[DataError], full_decode: bool) -> tuple[int, int, int]:
    """Check one sequence; returns (frames, frames with mask, frames with full frame)."""
    color = layout.frame_files(seq / layout.COLOR_DIR, layout.IMAGE_SUFFIXES, problems)
    if not color:
        problems.append(DataError(seq / layout.COLOR_DIR, "no frames; expected colour images named {i}.png"))
    intrin = layout.frame_files(seq / layout.INTRIN_DIR, (".txt",), problems)
    poses = layout.frame_files(seq / layout.POSES_DIR, (".txt",), problems)
    optional = {
        d: layout.frame_files(seq / d, suffixes, problems)
        for d, suffixes in (
            (layout.MASK_DIR, layout.IMAGE_SUFFIXES),
            (layout.REPROJ_DIR, (".txt",)),
            (layout.FULL_DIR, layout.IMAGE_SUFFIXES),
        )
        if (seq / d).is_dir()
    }
    for folder, files, ext in [(layout.INTRIN_DIR, intrin, ".txt"), (layout.POSES_DIR, poses, ".txt")] + [
        (d, f, ".txt" if d == layout.REPROJ_DIR else ".png") for d, f in optional.items()
    ]:
        _check_indices(seq, folder, files, color, ext, problems)

    sizes: dict[int, tuple[int, int]] = {}
    for i, p in color.items():
        size = _check_image(p, problems, full_decode)
        if size is not None:
            sizes[i] = size
    for i, p in optional.get(layout.MASK_DIR, {}).items():
        size = _check_image(p, problems, full_decode)
        if size is not None and i in sizes and size != sizes[i]:
            problems.append(DataError(p, f"mask is {size[0]}x{size[1]}, expected the crop size {sizes[i][0]}x{sizes[i][1]}"))
    for p in optional.get(layout.FULL_DIR, {}).values():
        _check_image(p, problems, full_decode)
    for p in intrin.values():
        _check(problems, lambda p=p: checked_K(layout.load_matrix(p, (3, 3)), p))
    for p in poses.values():
        _check(problems, lambda p=p: checked_pose(layout.load_matrix(p, (4, 4)), p))
    for p in optional.get(layout.REPROJ_DIR, {}).values():
        _check(problems, lambda p=p: layout.load_matrix(p, (8, 2)))
    intr = seq / layout.INTRINSICS_FILE
    if intr.is_file():
        _check(problems, lambda: checked_K(layout.parse_intrinsics(intr), intr))
    elif layout.FULL_DIR in optional:
        problems.append(DataError(intr, f"file not found; {layout.FULL_DIR}/ frames need the full-frame intrinsics"))
    return len(color), len(optional.get(layout.MASK_DIR, {})), len(optional.get(layout.FULL_DIR, {}))


def _check_indices(
    seq: Path, folder: str, files: dict[int, Path], color: dict[int, Path], ext: str, problems: list[DataError]
) -> None:
    """Report frames of ``color/`` without a file in ``folder`` and files without a colour frame."""
    if not (seq / folder).is_dir():
        problems.append(DataError(seq / folder, f"folder not found; expected {folder}/{{i}}{ext} for every color/{{i}}.png"))
        return
    for i in sorted(set(color) - set(files)):
        problems.append(DataError(seq / folder / f"{i}{ext}", f"file not found; expected one for {color[i].relative_to(seq)}"))
    for i in sorted(set(files) - set(color)):
        problems.append(DataError(files[i], f"no matching colour frame color/{i}.png (frame indices of {folder}/ and color/ differ)"))


def _check_image(path: Path, problems: list[DataError], full_decode: bool) -> tuple[int, int] | None:
    try:
        size = image_size(path)
    except DataError as e:
        problems.append(e)
        return None
    if full_decode and not decode_ok(path):
        problems.append(DataError(path, "image data cannot be decoded (corrupt PNG/JPEG)"))
        return None
    return size


def _check(problems: list[DataError], fn) -> None:
    try:
        fn()
    except DataError as e:
        problems.append(e)
