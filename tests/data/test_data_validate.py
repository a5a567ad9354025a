"""`check_dataset` finds each kind of problem and names the offending file."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from pgpose.data import check_dataset

SEQ = "cube-2"


def _write(rel: str, text: str) -> Callable[[Path], Path]:
    def corrupt(obj: Path) -> Path:
        (obj / rel).write_text(text)
        return obj / rel
    return corrupt


def _remove(rel: str) -> Callable[[Path], Path]:
    def corrupt(obj: Path) -> Path:
        (obj / rel).unlink()
        return obj / rel
    return corrupt


def _truncate(rel: str) -> Callable[[Path], Path]:
    def corrupt(obj: Path) -> Path:
        p = obj / rel
        p.write_bytes(p.read_bytes()[:40])
        return p
    return corrupt


def _extra_pose(obj: Path) -> Path:
    p = obj / SEQ / "poses_ba" / "9.txt"
    p.write_text((obj / SEQ / "poses_ba" / "0.txt").read_text())
    return p


CASES = {
    "missing K": (_remove(f"{SEQ}/intrin_ba/1.txt"), "file not found"),
    "missing pose": (_remove(f"{SEQ}/poses_ba/2.txt"), "file not found"),
    "missing mask": (_remove(f"{SEQ}/mask/0.png"), "file not found"),
    "pose without frame": (_extra_pose, "no matching colour frame"),
    "reflection": (_write(f"{SEQ}/poses_ba/1.txt", "1 0 0 0\n0 1 0 0\n0 0 -1 0.5\n0 0 0 1\n"), "det"),
    "scaled rotation": (_write(f"{SEQ}/poses_ba/1.txt", "2 0 0 0\n0 2 0 0\n0 0 2 0.5\n0 0 0 1\n"), "orthonormal"),
    "pose not 4x4": (_write(f"{SEQ}/poses_ba/0.txt", "1 0 0\n0 1 0\n"), "4x4"),
    "K not 3x3": (_write(f"{SEQ}/intrin_ba/0.txt", "1 0 0\n0 1 0\n"), "3x3"),
    "negative focal": (_write(f"{SEQ}/intrin_ba/2.txt", "-40 0 8\n0 40 8\n0 0 1\n"), "focal lengths must be positive"),
    "K not numeric": (_write(f"{SEQ}/intrin_ba/2.txt", "a b c\n"), "numeric"),
    "truncated png": (_truncate(f"{SEQ}/color/1.png"), "truncated"),
    "not an image": (_write(f"{SEQ}/mask/2.png", "hello"), "not a readable image"),
    "intrinsics key": (_write(f"{SEQ}/intrinsics.txt", "fx: 500\nfy: 500\ncx: 320\n"), "missing cy"),
    "intrinsics value": (_write(f"{SEQ}/intrinsics.txt", "fx: 500\nfy: x\ncx: 320\ncy: 240\n"), "not a number"),
    "box not 8x3": (_write("box3d_corners.txt", "0 0 0\n" * 7), "8x3"),
    "reproj box": (_write(f"{SEQ}/reproj_box/0.txt", "1 2\n"), "8x2"),
    "meta": (_write("meta.json", "{symmetric: yes}"), "JSON"),
}


def test_clean_dataset_has_no_problems(tiny_object: Path) -> None:
    report = check_dataset(tiny_object.parent)
    assert report.ok, report.problems
    (row,) = report.objects
    assert (row.object, row.sequences, row.frames, row.masks, row.full_frames) == ("0007-cube-toy", 2, 6, 6, 6)
    assert row.symmetric is True and row.diameter == pytest.approx(0.2) and row.diameter_source == "diameter.txt"


@pytest.mark.parametrize("case", list(CASES))
def test_each_problem_names_its_file(tiny_object: Path, case: str) -> None:
    corrupt, words = CASES[case]
    bad = corrupt(tiny_object)
    report = check_dataset(tiny_object.parent)
    assert not report.ok
    hits = [p for p in report.problems if p.path == bad]
    assert hits, f"no problem names {bad}: {[str(p) for p in report.problems]}"
    assert any(words in str(p) for p in hits), [str(p) for p in hits]
    assert str(bad) in str(hits[0])


def test_full_decode_finds_corrupt_pixels(tiny_object: Path) -> None:
    p = tiny_object / SEQ / "color" / "0.png"
    data = bytearray(p.read_bytes())
    data[60:120] = bytes(60)  # damage the compressed stream, keep header and IEND
    p.write_bytes(bytes(data))
    assert any(q.path == p for q in check_dataset(tiny_object, full_decode=True).problems)


def test_missing_folder_reported_once(tiny_object: Path) -> None:
    import shutil

    shutil.rmtree(tiny_object / SEQ / "poses_ba")
    problems = [p for p in check_dataset(tiny_object).problems if "poses_ba" in str(p.path)]
    assert len(problems) == 1 and "folder not found" in str(problems[0])


def test_missing_root(tmp_path: Path) -> None:
    report = check_dataset(tmp_path / "nope")
    assert not report.ok and "not found" in str(report.problems[0])


def test_two_files_of_one_frame_are_reported(tiny_object: Path) -> None:
    color = tiny_object / SEQ / "color"
    (color / "00.png").write_bytes((color / "0.png").read_bytes())
    report = check_dataset(tiny_object.parent)
    assert any(p.path == color and "both frame 0" in str(p) for p in report.problems), [str(p) for p in report.problems]


def test_zero_padded_names_pass(tiny_object: Path) -> None:
    seq = tiny_object / SEQ
    for d in ("color", "intrin_ba", "poses_ba"):
        for p in sorted((seq / d).iterdir()):
            p.rename(p.with_name(f"{int(p.stem):04d}{p.suffix}"))
    assert check_dataset(tiny_object.parent).ok
