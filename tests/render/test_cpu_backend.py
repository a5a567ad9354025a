"""The fast ``cpu`` backend against the ``torch`` reference: outputs and every gradient."""

from __future__ import annotations

import pytest
import torch

from pgpose.geometry import perturb_pose
from pgpose.render import rasterize

KEYS = ("rgb", "alpha", "depth", "plane_depth", "normal", "distance")
PARAMS = ("means", "quats", "scales", "opacities", "colors")


def _render_and_grads(s, backend, weights, bg):
    leaves = {n: s[n].clone().requires_grad_() for n in PARAMS}
    xi = torch.zeros(6, requires_grad=True)
    T = s["T_cam_world"].clone().requires_grad_()
    out = rasterize(**leaves, K=s["K"], T_cam_world=perturb_pose(T, xi), width=s["width"], height=s["height"],
                    background=bg, backend=backend)
    out["means2d"].retain_grad()
    loss = sum((out[k] * weights[k]).sum() for k in KEYS)
    loss.backward()
    grads = {n: leaves[n].grad for n in PARAMS}
    grads.update(xi=xi.grad, T=T.grad, means2d=out["means2d"].grad)
    return out, grads


@pytest.mark.parametrize(
    "seed,sh,n,opacity",
    [(0, None, 200, (0.2, 0.95)), (1, 0, 150, (0.5, 1.0)), (2, 1, 150, (0.2, 0.9)), (3, 2, 250, (0.6, 1.0)),
     (4, 3, 200, (0.3, 0.9))],
)
def test_cpu_matches_reference(scene, seed, sh, n, opacity):
    s = scene(n, seed=seed, width=53, height=37, sh_degree=sh, opacity_range=opacity,
              principal=(31.0, 11.5), focal=(45.0, 58.0))
    g = torch.Generator().manual_seed(seed)
    weights = {k: torch.rand(37, 53, 3 if k in ("rgb", "normal") else 1, generator=g).squeeze(-1) for k in KEYS}
    bg = torch.tensor([0.3, 0.6, 0.1])
    ref, ref_g = _render_and_grads(s, "torch", weights, bg)
    fast, fast_g = _render_and_grads(s, "cpu", weights, bg)
    for k in KEYS:
        scale = max(ref[k].abs().max().item(), 1.0)
        assert torch.allclose(fast[k], ref[k], rtol=1e-4, atol=2e-5 * scale), k
    assert torch.equal(fast["radii"], ref["radii"])
    for k, r in ref_g.items():
        atol = 1e-5 * max(r.abs().max().item(), 1e-6)
        assert torch.allclose(fast_g[k], r, rtol=1e-4, atol=atol), (k, (fast_g[k] - r).abs().max(), r.abs().max())


def test_cpu_thread_count_does_not_change_results(scene):
    from pgpose import registry

    s = scene(150, seed=5)
    one = registry.build("rasterizer", "cpu", {"num_threads": 1})(**s)
    two = registry.build("rasterizer", "cpu", {"num_threads": 2})(**s)
    for k in KEYS:
        assert torch.equal(one[k], two[k]), k
