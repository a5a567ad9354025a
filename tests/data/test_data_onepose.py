"""Reader/writer round trip of the OnePose layout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from pgpose import registry
from pgpose.data import find_objects, read_dataset, read_object
from pgpose.data.layout import format_intrinsics, parse_intrinsics, parse_object_name
from pgpose.data.writer import write_frame
from pgpose.errors import DataError, ShapeError


def test_round_trip(tiny_object: Path) -> None:
    obj = read_object(tiny_object)
    assert (obj.object_id, obj.name, obj.category) == ("0007", "cube", "toy")
    assert obj.symmetric and obj.diameter == pytest.approx(0.2)
    assert obj.box3d.shape == (8, 3)
    assert [s.name for s in obj.sequences] == ["cube-1", "cube-2"]
    assert obj.reference.name == "cube-1" and [s.name for s in obj.tests] == ["cube-2"]
    seq = obj.reference
    assert seq.full_K[0, 0] == 500 and seq.full_K[1, 2] == 240 and seq.full_size == (32, 32)
    f = seq.frames[2]
    assert f.index == 2 and f.K[0, 0] == pytest.approx(42.0)
    np.testing.assert_allclose(f.T_cam_obj[:3, :3] @ f.T_cam_obj[:3, :3].T, np.eye(3), atol=1e-9)
    assert f.reproj_box.shape == (8, 2)
    assert f.image().shape == (16, 16, 3) and f.full_image().shape == (32, 32, 3)
    assert f.mask().sum() == 48


def test_lazy_frames_hold_paths(tiny_object: Path) -> None:
    f = read_object(tiny_object).reference.frames[0]
    assert f.image_path.name == "0.png" and f.mask_path.parent.name == "mask"
    assert f.full_image_path.parent.name == "color_full"


def test_find_objects_root_or_object(tmp_path: Path, tiny_object_factory) -> None:
    obj = tiny_object_factory(tmp_path)
    (tmp_path / "notes").mkdir()
    assert find_objects(tmp_path) == [obj]
    assert find_objects(obj) == [obj]
    assert [o.name for o in read_dataset(tmp_path, "0007*")] == ["cube"]
    with pytest.raises(DataError, match="no object folder matches"):
        read_dataset(tmp_path, "9*")
    with pytest.raises(DataError, match="no object folder found"):
        find_objects(tmp_path / "notes")


def test_diameter_sources(tmp_path: Path, tiny_object_factory) -> None:
    obj = tiny_object_factory(tmp_path, diameter=None)
    assert read_object(obj).diameter == pytest.approx(np.sqrt(3) * 0.1)  # box diagonal
    trimesh.creation.box((0.3, 0.0001, 0.0001)).export(obj / "model.ply")
    assert read_object(obj).diameter == pytest.approx(0.3, rel=1e-3)  # model
    assert read_object(obj).model_path.name == "model.ply"
    (obj / "diameter.txt").write_text("abc\n")
    with pytest.raises(DataError, match="diameter.txt"):
        read_object(obj)


def test_registered_dataset_component(tiny_object: Path) -> None:
    ds = registry.build("dataset", "onepose", {"root": str(tiny_object.parent)})
    assert [o.name for o in ds.load()] == ["cube"]
    with pytest.raises(DataError, match="no dataset root"):
        registry.build("dataset", "onepose").load()


def test_reader_errors_name_the_file(tiny_object: Path) -> None:
    bad = tiny_object / "cube-2" / "poses_ba" / "1.txt"
    bad.write_text("1 0 0 0\n0 1 0 0\n0 0 -1 0\n0 0 0 1\n")  # det -1
    with pytest.raises(DataError) as e:
        read_object(tiny_object)
    assert e.value.path == bad and "det" in str(e.value)
    with pytest.raises(DataError, match="<id>-<name>-<category>"):
        read_object(tiny_object / "cube-1")


def test_intrinsics_text_round_trip(tmp_path: Path) -> None:
    K = np.array([[912.5, 0, 481.25], [0, 910.0, 355.5], [0, 0, 1]])
    text = format_intrinsics(K)
    assert text.splitlines()[0] == "fx: 912.5"
    (tmp_path / "intrinsics.txt").write_text(text)
    np.testing.assert_array_equal(parse_intrinsics(tmp_path / "intrinsics.txt"), K)


def test_object_name_parsing() -> None:
    assert parse_object_name("0801-cat-toy").folder == "0801-cat-toy"
    assert parse_object_name("0408-colorbox-box-big").category == "box-big"
    assert parse_object_name("cat-1") is None


def test_writer_checks_shapes(tmp_path: Path) -> None:
    img = np.zeros((8, 8, 3), np.uint8)
    with pytest.raises(ShapeError, match="reproj_box"):
        write_frame(tmp_path, 0, img, np.eye(3), np.eye(4), np.zeros((4, 2)))
    with pytest.raises(ShapeError, match="mask"):
        write_frame(tmp_path, 0, img, np.eye(3), np.eye(4), np.zeros((8, 2)), mask=np.zeros((4, 4)))


def _rename_padded(seq: Path, folders: tuple[str, ...]) -> None:
    for d in folders:
        for p in sorted((seq / d).iterdir()):
            if p.stem.isdigit():
                p.rename(p.with_name(f"{int(p.stem):04d}{p.suffix}"))


def test_zero_padded_frame_names_read_like_plain_ones(tiny_object: Path) -> None:
    """``color/0001.png`` goes with ``intrin_ba/0001.txt`` (or an unpadded ``1.txt``)."""
    before = read_object(tiny_object)
    masks = [f.mask() for f in before.reference.frames]
    seq = tiny_object / "cube-1"
    _rename_padded(seq, ("color", "mask", "color_full", "intrin_ba", "poses_ba"))  # reproj_box stays unpadded
    after = read_object(tiny_object)
    assert len(after.reference.frames) == len(before.reference.frames)
    for a, b, m in zip(before.reference.frames, after.reference.frames, masks):
        assert a.index == b.index and b.image_path.name == f"{a.index:04d}.png"
        np.testing.assert_array_equal(a.K, b.K)
        np.testing.assert_array_equal(a.T_cam_obj, b.T_cam_obj)
        np.testing.assert_array_equal(a.reproj_box, b.reproj_box)
        np.testing.assert_array_equal(m, b.mask())


def test_two_files_of_one_frame_are_an_error(tiny_object: Path) -> None:
    color = tiny_object / "cube-1" / "color"
    (color / "01.png").write_bytes((color / "1.png").read_bytes())
    with pytest.raises(DataError, match=r"1\.png and 01\.png are both frame 1|01\.png and 1\.png are both frame 1"):
        read_object(tiny_object)


@pytest.mark.parametrize("kind", ["0/1 labels", "16-bit", "colour", "soft 0-255"])
def test_masks_of_every_common_encoding_read_alike(tmp_path: Path, kind: str) -> None:
    import cv2

    from pgpose.types import read_mask

    truth = np.zeros((12, 10), bool)
    truth[3:9, 2:7] = True
    img = {
        "0/1 labels": truth.astype(np.uint8),
        "16-bit": truth.astype(np.uint16) * 65535,
        "colour": np.stack([np.zeros_like(truth), truth, np.zeros_like(truth)], -1).astype(np.uint8) * 200,
        "soft 0-255": np.where(truth, 220, 30).astype(np.uint8),
    }[kind]
    cv2.imwrite(str(tmp_path / "m.png"), img)
    np.testing.assert_array_equal(read_mask(tmp_path / "m.png"), truth)


def test_jpeg_size_is_read_past_a_large_metadata_block(tmp_path: Path) -> None:
    """A camera JPEG whose EXIF / XMP segments fill more than the first 64 KiB before its frame header."""
    import cv2

    from pgpose.data.files import image_size

    ok, buf = cv2.imencode(".jpg", np.full((30, 50, 3), 128, np.uint8))
    data = buf.tobytes()
    app = b"".join(b"\xff\xe1" + (65535).to_bytes(2, "big") + bytes(65533) for _ in range(2))  # two 64 KiB APP1 blocks
    (tmp_path / "big.jpg").write_bytes(data[:2] + app + data[2:])
    assert image_size(tmp_path / "big.jpg") == (50, 30)
    (tmp_path / "nohdr.jpg").write_bytes(data[:2] + app + b"\xff\xd9")
    with pytest.raises(DataError, match="no frame header"):
        image_size(tmp_path / "nohdr.jpg")
