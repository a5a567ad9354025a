"""Reconstruction losses: the boundary band and the weighted photometric + silhouette loss."""

from __future__ import annotations

import torch

from pgpose.representations.losses import boundary_band, photometric_loss


def _square_mask(size: int = 12, lo: int = 3, hi: int = 9) -> torch.Tensor:
    m = torch.zeros(size, size)
    m[lo:hi, lo:hi] = 1.0
    return m


def test_boundary_band_leaves_out_pixels_next_to_the_other_label() -> None:
    m = _square_mask()
    w = boundary_band(m, 1)
    assert torch.equal(boundary_band(m, 0), torch.ones_like(m))
    # Inside ring (rows/cols 3 and 8 of the square) and outside ring (2 and 9) are left out.
    assert float(w[3, 5]) == 0.0 and float(w[8, 5]) == 0.0 and float(w[5, 3]) == 0.0
    assert float(w[2, 5]) == 0.0 and float(w[9, 5]) == 0.0 and float(w[2, 2]) == 0.0
    # Pixels two away from the boundary still count, on both sides.
    assert float(w[4, 5]) == 1.0 and float(w[1, 5]) == 1.0 and float(w[5, 5]) == 1.0
    assert int((w == 0).sum()) == 8 * 8 - 4 * 4  # the 8x8 ring band around the 6x6 square's edge
    assert int((boundary_band(m, 2) == 0).sum()) > int((w == 0).sum())


def test_weights_none_and_all_ones_give_the_same_loss() -> None:
    g = torch.Generator().manual_seed(0)
    rgb, image = torch.rand(12, 12, 3, generator=g), torch.rand(12, 12, 3, generator=g)
    alpha, bg, m = torch.rand(12, 12, generator=g), torch.rand(3, generator=g), _square_mask()
    a = photometric_loss(rgb, alpha, image, m, bg, 0.7)
    b = photometric_loss(rgb, alpha, image, m, bg, 0.7, torch.ones_like(m))
    assert torch.allclose(a, b, atol=1e-6)


def test_band_pixels_carry_no_gradient() -> None:
    g = torch.Generator().manual_seed(1)
    m = _square_mask()
    w = boundary_band(m, 1)
    rgb = torch.rand(12, 12, 3, generator=g, requires_grad=True)
    alpha = torch.rand(12, 12, generator=g, requires_grad=True)
    loss = photometric_loss(rgb, alpha, torch.rand(12, 12, 3, generator=g), m, torch.rand(3, generator=g), 1.0, w)
    loss.backward()
    band = w == 0
    assert torch.all(alpha.grad[band] == 0) and torch.all(rgb.grad[band] == 0)
    assert torch.all(alpha.grad[~band] != 0)


def test_trainer_with_a_boundary_band_trains() -> None:
    from pgpose.representations.densify import DensifyConfig
    from pgpose.representations.gaussians import GaussianModel
    from pgpose.representations.trainer import GaussianTrainer, OptimConfig
    from pgpose.representations.views import TrainView

    m = torch.zeros(24, 24)
    m[6:18, 6:18] = 1.0
    image = m[..., None] * torch.tensor([0.8, 0.3, 0.2])
    K = torch.tensor([[40.0, 0, 12], [0, 40.0, 12], [0, 0, 1]])
    T = torch.eye(4)
    T[2, 3] = 1.0
    view = TrainView(image, m, K, T, 0)
    pts = torch.rand(200, 3, generator=torch.Generator().manual_seed(2)) * 0.2 - 0.1
    model = GaussianModel.from_points(pts, sh_degree=0)
    tr = GaussianTrainer(model, [view], 0.3, 100, OptimConfig(), DensifyConfig(), boundary_band=1)
    assert tr.band_weights is not None and torch.equal(tr.band_weights[0], boundary_band(m, 1))
    tr.run()
    photo = [h["photo"] for h in tr.history]  # random backgrounds: compare averages
    assert sum(photo[-20:]) < sum(photo[:20])
