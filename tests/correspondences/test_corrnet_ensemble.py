"""Tests of combining several CorrNets' predictions (``pgpose.correspondences.learned.ensemble``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pgpose.config import to_dict
from pgpose.correspondences.learned import CorrNet, CorrNetConfig, CorrNetModel
from pgpose.correspondences.learned.ensemble import align_to_first, combine
from pgpose.correspondences.learned.symmetry import axis_rotations, symmetric_targets
from pgpose.errors import ShapeError


def _members(m: int = 2, h: int = 6, w: int = 5, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(m, h, w, generator=g), torch.randn(m, 3, h, w, generator=g),
            torch.randn(m, h, w, generator=g) * 0.5 - 2)


def test_one_member_is_returned_as_it_is():
    p, c, s = _members(1)
    out = combine(p, c, s)
    assert all(torch.equal(a, b) for a, b in zip(out, (p[0], c[0], s[0])))


def test_agreeing_members_keep_their_prediction():
    p, c, s = _members(1)
    out_p, out_c, out_s = combine(p.repeat(3, 1, 1), c.repeat(3, 1, 1, 1), s.repeat(3, 1, 1))
    assert torch.allclose(out_p, p[0]) and torch.allclose(out_c, c[0], atol=1e-6)
    assert torch.allclose(out_s, s[0], atol=1e-5)  # no spread: the log-scale is the members'


def test_the_confident_member_weighs_more_and_disagreement_lowers_confidence():
    p, c, s = _members(2)
    s[0], s[1] = -6.0, 0.0  # member 0 far more confident everywhere
    _, out_c, out_s = combine(p, c, s)
    assert ((out_c - c[0]).abs().amax() < 0.01 * (c[1] - c[0]).abs().amax())
    agree = combine(p, c[:1].repeat(2, 1, 1, 1), s)[2]
    assert (out_s >= agree - 1e-6).all() and (out_s > agree + 1e-3).float().mean() > 0.9
    # the probability is the members' mean
    assert torch.allclose(combine(p, c, s)[0], p.mean(0))


def test_combine_checks_shapes():
    p, c, s = _members(2)
    with pytest.raises(ShapeError, match="ensemble.combine"):
        combine(p, c[:, :2], s)
    with pytest.raises(ShapeError, match="ensemble.combine"):
        combine(p[:1], c, s)


def test_align_turns_a_member_about_the_axis_onto_the_first():
    scale = torch.tensor([0.03, 0.03, 0.06])
    rots = axis_rotations(2, 36)
    _, c, _ = _members(1, 8, 8)
    prob = torch.ones(2, 8, 8)
    turned = symmetric_targets(c, rots[7:8], scale)[0]  # member 1: member 0 turned by 70 degrees
    aligned = align_to_first(torch.cat([c, turned]), prob, rots, scale)
    assert torch.allclose(aligned[0], c[0]) and torch.allclose(aligned[1], c[0], atol=1e-5)
    # no object pixel in common: left as it is
    prob[1] = 0
    kept = align_to_first(torch.cat([c, turned]), prob, rots, scale)
    assert torch.equal(kept[1], turned[0])


def _weights(seeds, symmetric=False):
    cfg = CorrNetConfig(size=32, width=4)
    states = []
    for seed in seeds:
        torch.manual_seed(seed)
        states.append(CorrNet(cfg.width).eval().state_dict())
    return {"version": 1, "state_dict": states[0], "members": states[1:], "config": to_dict(cfg),
            "centre": [0.0, 0.0, 0.01], "half_extent": [0.03, 0.03, 0.06], "symmetric": symmetric, "axis": 2}


@pytest.mark.parametrize("symmetric", [False, True])
def test_model_with_members(symmetric):
    image = np.random.default_rng(0).integers(0, 255, (40, 40, 3), dtype=np.uint8)
    single = CorrNetModel(_weights([0], symmetric))
    same = CorrNetModel(_weights([0, 0], symmetric))
    pair = CorrNetModel(_weights([0, 1], symmetric))
    assert len(single.nets) == 1 and len(pair.nets) == 2 and pair.net is pair.nets[0]
    a, b, c = single.predict(image), same.predict(image), pair.predict(image)
    assert np.allclose(a.prob, b.prob) and np.allclose(a.coords, b.coords, atol=1e-6)
    assert np.allclose(a.log_scale, b.log_scale, atol=1e-5)
    other = CorrNetModel(_weights([1], symmetric)).predict(image)
    assert np.allclose(c.prob, (a.prob + other.prob) / 2, atol=1e-6)
    assert c.coords.shape == a.coords.shape and not np.allclose(c.coords, a.coords)
