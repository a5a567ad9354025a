"""What `run_eval` checks about its objects before it builds anything."""

from __future__ import annotations

import shutil

import pytest

from pgpose.errors import DataError
from pgpose.eval.session import select_objects


def test_a_test_frame_without_its_pose_is_named_before_any_build(tiny_object, tmp_path) -> None:
    root = tmp_path / "data"
    obj = shutil.copytree(tiny_object, root / tiny_object.name)
    seq = next(p for p in obj.iterdir() if p.name.endswith("-2"))
    (seq / "poses_ba" / "1.txt").unlink()
    with pytest.raises(DataError, match=r"test frames \[1\] have no ground-truth pose") as e:
        select_objects(root, None)
    assert e.value.path == seq / "poses_ba"


def test_an_object_without_test_sequences_is_named(tiny_object, tmp_path) -> None:
    root = tmp_path / "data"
    obj = shutil.copytree(tiny_object, root / tiny_object.name)
    for p in obj.iterdir():
        if p.name.endswith("-2"):
            shutil.rmtree(p)
    with pytest.raises(DataError, match="no test sequence"):
        select_objects(root, None)


def test_an_output_folder_that_is_a_file_is_refused(tiny_object, tmp_path) -> None:
    from pgpose.eval.runner import EvalSettings
    from pgpose.eval.session import run_eval
    from pgpose.record import RecordStore

    (tmp_path / "out").write_text("")
    with pytest.raises(DataError, match="output folder is a file"):
        run_eval(tiny_object.parent, EvalSettings(profile="quick"), RecordStore(tmp_path / "s"), tmp_path / "out")


def test_a_broken_sibling_does_not_block_the_chosen_object(tiny_object, tmp_path) -> None:
    from pgpose.cli._common import find_object

    root = tmp_path / "data"
    shutil.copytree(tiny_object, root / tiny_object.name)
    broken = shutil.copytree(tiny_object, root / "0009-junk-thing")
    (broken / "box3d_corners.txt").write_text("1 2 3\n")
    with pytest.raises(DataError, match="box3d_corners"):
        select_objects(root, None)
    (obj,) = select_objects(root, ["box"])
    assert obj.path.name == tiny_object.name
    assert find_object(root, "box").path.name == tiny_object.name
    with pytest.raises(DataError, match="objects here: box, junk"):
        find_object(root, "teapot")
