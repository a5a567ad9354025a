"""The dataset segmenter reads stored masks and explains when there are none."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from pgpose import registry
from pgpose.errors import DataError, ShapeError
from pgpose.types import Frame

K = np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]])


def test_reads_mask(tmp_path):
    true = np.zeros((48, 64), bool)
    true[10:30, 20:50] = True
    cv2.imwrite(str(tmp_path / "0.png"), true.astype(np.uint8) * 255)
    frame = Frame(0, tmp_path / "img.png", K, mask_path=tmp_path / "0.png")
    seg = registry.build("segmenter", "dataset")
    np.testing.assert_array_equal(seg.segment(frame), true)
    out = seg.segment_sequence([frame, frame], np.zeros((8, 3)))
    assert len(out) == 2 and out[1].dtype == bool
    with pytest.raises(ShapeError, match="image is"):
        seg.segment(frame, np.zeros((10, 10, 3), np.uint8))


def test_no_masks_error_names_frame_and_fallback(tmp_path):
    frame = Frame(7, tmp_path / "7.png", K)
    seg = registry.build("segmenter", "dataset")
    with pytest.raises(DataError, match=r"frame 7 has no object mask.*--set segmenter=box-grabcut"):
        seg.segment(frame)
    with pytest.raises(DataError, match=r"mask file not found \(mask of frame 7\).*box-grabcut"):
        seg.segment(dataclasses.replace(frame, mask_path=tmp_path / "missing.png"))
