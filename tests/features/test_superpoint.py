"""SuperPoint network plumbing with random weights, and the weights-loading errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pgpose import registry
from pgpose.errors import ConfigError, DataError
from pgpose.features.superpoint import SUPERPOINT_LAYERS, SuperPointNet, heatmap_from_logits, nms_mask


@pytest.fixture(scope="module")
def sp(superpoint_weights):
    return registry.build("feature", "superpoint", {"weights": str(superpoint_weights), "max_keypoints": 200})


def test_state_dict_uses_original_key_names():
    keys = set(SuperPointNet().state_dict())
    assert keys == {f"{n}.{p}" for n, *_ in SUPERPOINT_LAYERS for p in ("weight", "bias")}
    assert SuperPointNet().conv4b.out_channels == 128 and SuperPointNet().convPb.out_channels == 65


def test_network_shapes():
    torch.manual_seed(0)
    with torch.no_grad():
        logits, desc = SuperPointNet()(torch.rand(2, 1, 48, 64))
    assert logits.shape == (2, 65, 6, 8) and desc.shape == (2, 256, 6, 8)
    torch.testing.assert_close(desc.norm(dim=1), torch.ones(2, 6, 8))
    heat = heatmap_from_logits(logits)
    assert heat.shape == (2, 1, 48, 64) and float(heat.min()) >= 0 and float(heat.max()) <= 1


def test_nms_keeps_local_maxima_only():
    heat = torch.zeros(1, 1, 9, 9)
    heat[0, 0, 4, 4], heat[0, 0, 4, 5], heat[0, 0, 0, 0] = 1.0, 0.5, 0.3
    keep = nms_mask(heat, 2) & (heat > 0)
    assert torch.nonzero(keep[0, 0]).tolist() == [[0, 0], [4, 4]]


def test_extract_odd_size(sp, image, mask):
    img = image[:101, :133]  # not multiples of 8: padded internally
    kps = sp.extract(img, mask[:101, :133])
    assert 0 < len(kps) <= 200 and kps.desc.shape == (len(kps), 256) and kps.desc.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(kps.desc, axis=1), 1.0, rtol=1e-5)
    rows, cols = kps.pixels().T
    assert rows.max() < 101 - 4 and cols.max() < 133 - 4 and rows.min() >= 4 and cols.min() >= 4
    assert mask[rows, cols].all()
    np.testing.assert_array_equal(kps.xy % 1.0, 0.5)  # heatmap pixel centres


def test_missing_weights_errors(tmp_path, superpoint_weights):
    with pytest.raises(ConfigError, match=r"--set initializer\.features\.weights="):
        registry.build("feature", "superpoint")
    with pytest.raises(DataError, match="not found.*no SuperPoint weights can be downloaded"):
        registry.build("feature", "superpoint", weights=str(tmp_path / "nope.pth"))
    state = torch.load(superpoint_weights, weights_only=True)
    state.pop("convDb.bias")
    state["extra.weight"] = torch.zeros(1)
    bad = tmp_path / "bad.pth"
    torch.save({"state_dict": {f"module.{k}": v for k, v in state.items()}}, bad)
    with pytest.raises(
        DataError, match=r"missing keys \['convDb.bias'\]; unexpected keys \['extra.weight'\]"
    ):
        registry.build("feature", "superpoint", weights=str(bad))
    (tmp_path / "junk.pth").write_text("not a checkpoint")
    with pytest.raises(DataError, match="cannot read"):
        registry.build("feature", "superpoint", weights=str(tmp_path / "junk.pth"))


def test_wrapped_checkpoint_loads(tmp_path, superpoint_weights, image):
    state = torch.load(superpoint_weights, weights_only=True)
    wrapped = tmp_path / "wrapped.pth"
    torch.save({"model_state_dict": {f"module.{k}": v for k, v in state.items()}}, wrapped)
    a = registry.build("feature", "superpoint", weights=str(wrapped)).extract(image)
    b = registry.build("feature", "superpoint", weights=str(superpoint_weights)).extract(image)
    np.testing.assert_array_equal(a.xy, b.xy)
