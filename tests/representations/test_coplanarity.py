"""``L_plane`` (:func:`coplanarity_loss`): residuals and normal alignment, uniform or weighted by footprint."""

from __future__ import annotations

import torch

from pgpose.representations.losses import coplanarity_loss


def _setup(dtype=torch.float64):
    g = torch.Generator().manual_seed(0)
    means = torch.randn(12, 3, generator=g, dtype=dtype)
    normals = torch.nn.functional.normalize(torch.randn(12, 3, generator=g, dtype=dtype), dim=-1)
    labels = torch.tensor([0, 0, 1, -1, 1, 0, -1, 1, 0, 1, 0, 1])
    pn = torch.nn.functional.normalize(torch.randn(2, 3, generator=g, dtype=dtype), dim=-1)
    pc = torch.randn(2, 3, generator=g, dtype=dtype)
    return means, normals, labels, pn, pc


def test_uniform_alignment_weights_give_the_unweighted_loss() -> None:
    means, normals, labels, pn, pc = _setup()
    plain = coplanarity_loss(means, normals, labels, pn, pc, 2.0, 0.5)
    ones = coplanarity_loss(means, normals, labels, pn, pc, 2.0, 0.5, align_weights=torch.full((12,), 3.0, dtype=torch.float64))
    assert torch.allclose(plain, ones)


def test_alignment_weights_weigh_each_gaussians_misalignment() -> None:
    means, normals, labels, pn, pc = _setup()
    w = torch.arange(1.0, 13.0, dtype=torch.float64)
    got = coplanarity_loss(means, normals, labels, pn, pc, 2.0, 0.5, align_weights=w)
    sel = labels >= 0
    n_p = pn[labels[sel]]
    resid = ((means[sel] - pc[labels[sel]]) * n_p).sum(-1) / 2.0
    align = 1.0 - (normals[sel] * n_p).sum(-1).abs()
    want = (resid**2).mean() + 0.5 * (w[sel] * align).sum() / w[sel].sum()
    assert torch.allclose(got, want)


def test_gradients_match_finite_differences_and_skip_the_weights() -> None:
    means, normals, labels, pn, pc = _setup()
    w = torch.rand(12, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) + 0.1
    means.requires_grad_(True)
    normals.requires_grad_(True)
    torch.autograd.gradcheck(lambda m, n: coplanarity_loss(m, n, labels, pn, pc, 2.0, 0.5, align_weights=w),
                             (means, normals))
    wg = w.clone().requires_grad_(True)
    coplanarity_loss(means, normals, labels, pn, pc, 2.0, 0.5, align_weights=wg).backward()
    assert wg.grad is None or float(wg.grad.abs().sum()) == 0.0  # a weight is a share, not a parameter


def test_no_assigned_gaussian_gives_zero_with_a_gradient() -> None:
    means, normals, _, pn, pc = _setup()
    means.requires_grad_(True)
    loss = coplanarity_loss(means, normals, torch.full((12,), -1), pn, pc, 2.0, align_weights=torch.ones(12))
    loss.backward()
    assert float(loss.detach()) == 0.0 and means.grad is not None


def test_footprints_are_opacity_times_the_two_longest_scales() -> None:
    from pgpose.representations.gaussians import GaussianModel
    from pgpose.representations.pgs import PGSConfig, footprints

    scales = torch.tensor([[0.1, 0.02, 0.3], [0.5, 0.5, 0.001]])
    model = GaussianModel(torch.zeros(2, 3), torch.tensor([[1.0, 0, 0, 0]] * 2), scales.log(),
                          torch.logit(torch.tensor([0.5, 0.9])), torch.zeros(2, 1, 3))
    assert torch.allclose(footprints(model), torch.tensor([0.5 * 0.1 * 0.3, 0.9 * 0.5 * 0.5]))
    assert PGSConfig().footprint_alignment is False  # an option: it costs poses (README)
