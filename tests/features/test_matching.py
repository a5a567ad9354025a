"""FLANN / brute-force descriptor matching with the ratio test."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose import registry
from pgpose.errors import ShapeError
from pgpose.features.matching import knn_descriptors, match_descriptors

SHIFT = np.array([5.0, 3.0])  # (dx, dy) of the shifted image


@pytest.mark.parametrize("name", ["sift", "orb", "akaze"])
@pytest.mark.parametrize("exact_below", [0, 10**6], ids=["flann", "exact"])
def test_shifted_image_matches_identity(name, exact_below, image):
    ext = registry.build("feature", name)
    shifted = np.roll(image, (int(SHIFT[1]), int(SHIFT[0])), axis=(0, 1))
    a, b = ext.extract(image), ext.extract(shifted)
    pairs, dist = match_descriptors(
        a.desc, b.desc, binary=ext.binary, exact_below=exact_below, cross_check=True
    )
    assert pairs.shape[1] == 2 and pairs.dtype == np.int64 and dist.shape == (len(pairs),)
    offset = b.xy[pairs[:, 1]] - a.xy[pairs[:, 0]]
    correct = np.all(np.abs(offset - SHIFT) < 1.5, axis=1)
    assert len(pairs) >= (8 if name == "akaze" else 20) and correct.mean() > 0.9


def test_deterministic_flann():
    rng = np.random.default_rng(1)
    ref = rng.random((600, 32)).astype(np.float32)
    query = ref[::3] + 0.01 * rng.random((200, 32)).astype(np.float32)
    for binary, q, r in [
        (False, query, ref),
        (True, (query * 255).astype(np.uint8), (ref * 255).astype(np.uint8)),
    ]:
        runs = [match_descriptors(q, r, binary=binary, exact_below=0, checks=8, seed=3) for _ in range(3)]
        for p, d in runs[1:]:
            np.testing.assert_array_equal(p, runs[0][0])
            np.testing.assert_array_equal(d, runs[0][1])


def test_ratio_test_and_cross_check():
    ref = np.eye(4, 8, dtype=np.float32)
    query = np.concatenate([ref[[2, 0]], 0.5 * (ref[[1]] + ref[[3]])])  # last one is ambiguous
    pairs, dist = match_descriptors(query, ref, binary=False)
    np.testing.assert_array_equal(pairs, [[0, 2], [1, 0]])
    np.testing.assert_allclose(dist, 0.0, atol=1e-6)
    dup = np.concatenate([query[:1], query[:1]])  # two queries want the same reference
    pairs, _ = match_descriptors(dup, ref, binary=False, cross_check=True)
    assert len(pairs) == 1


@pytest.mark.parametrize("binary", [False, True])
def test_empty_and_tiny_inputs(binary):
    dtype = np.uint8 if binary else np.float32
    some = np.ones((5, 16), dtype)
    for q, r in [(np.zeros((0, 16), dtype), some), (some, np.zeros((0, 16), dtype)), (some, some[:1])]:
        pairs, dist = match_descriptors(q, r, binary=binary)
        assert pairs.shape == (0, 2) and dist.shape == (0,)
    idx, d = knn_descriptors(some, some[:1], 2, binary=binary)
    assert idx[0, 1] == -1 and np.isinf(d[0, 1])


def test_bad_inputs():
    f = np.zeros((3, 8), np.float32)
    with pytest.raises(ShapeError, match="widths"):
        match_descriptors(f, np.zeros((3, 9), np.float32), binary=False)
    with pytest.raises(ShapeError, match="uint8"):
        match_descriptors(f, f, binary=True)
    with pytest.raises(ShapeError, match="binary=True"):
        match_descriptors(f.astype(np.uint8), f.astype(np.uint8), binary=False)
    with pytest.raises(ShapeError, match="ratio"):
        match_descriptors(f, f, binary=False, ratio=1.5)
