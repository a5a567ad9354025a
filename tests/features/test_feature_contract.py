"""The common interface of every registered feature extractor."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose import registry
from pgpose.features.base import FeatureExtractor, Keypoints


@pytest.fixture(params=registry.list("feature"))
def extractor(request, superpoint_weights):
    name = request.param
    cfg = {"weights": str(superpoint_weights)} if name == "superpoint" else None
    return registry.build("feature", name, cfg)


def test_interface(extractor, image, mask):
    assert isinstance(extractor, FeatureExtractor)
    assert isinstance(extractor.binary, bool) and extractor.name
    kps = extractor.extract(image, mask)
    assert isinstance(kps, Keypoints) and len(kps) > 0
    n = len(kps)
    assert kps.xy.shape == (n, 2) and kps.xy.dtype == np.float32
    assert kps.scores.shape == (n,) and kps.scores.dtype == np.float32
    assert kps.desc.shape == (n, extractor.descriptor_dim)
    assert kps.desc.dtype == (np.uint8 if extractor.binary else np.float32)
    rows, cols = kps.pixels().T
    assert mask[rows, cols].all()
    assert np.all(np.diff(kps.scores) <= 0)


def test_deterministic(extractor, image):
    a, b = extractor.extract(image), extractor.extract(image)
    np.testing.assert_array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(a.desc, b.desc)


def test_empty_mask(extractor, image):
    kps = extractor.extract(image, np.zeros(image.shape[:2], bool))
    assert len(kps) == 0 and kps.desc.shape == (0, extractor.descriptor_dim)
