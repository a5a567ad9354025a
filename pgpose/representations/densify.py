"""Adaptive density control of 3DGS: clone, split and prune by view-space gradient.

A strategy in the gsplat style: a dataclass config plus external state (per-Gaussian gradient
accumulators), acting on a :class:`~pgpose.representations.gaussians.GaussianModel` and the Adam
optimiser that trains it (the optimiser's moments follow every clone, split and prune).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from pgpose.config import cfg_field
from pgpose.representations.gaussians import GaussianModel, quat_to_rotmat

PARAM_NAMES = ("means", "quats", "log_scales", "opacity_logits", "sh")


@dataclass
class DensifyConfig:
    """Schedule and thresholds of adaptive density control (fractions are of the schedule)."""

    start: float = cfg_field(0.05, "start densifying after this fraction of the iterations")
    stop: float = cfg_field(0.6, "stop densifying after this fraction of the iterations")
    every: int = cfg_field(100, "densify every this many iterations")
    grad_threshold: float = cfg_field(0.0002, "mean view-space gradient (NDC units, as 3DGS) that triggers densification")
    percent_dense: float = cfg_field(0.01, "Gaussians larger than this fraction of the diameter are split, smaller cloned")
    prune_opacity: float = cfg_field(0.005, "prune Gaussians below this opacity")
    prune_scale: float = cfg_field(0.25, "prune Gaussians larger than this fraction of the diameter")
    max_gaussians: int = cfg_field(40000, "never grow beyond this many Gaussians")
    reset_opacity_at: tuple[float, ...] = cfg_field((), "fractions of the schedule at which opacities are reset to 0.01")


class Densifier:
    """Accumulates view-space gradients and applies clone/split/prune (3DGS Sec. 5).

    Args:
        cfg: the schedule.
        diameter: object diameter (metres), the scene extent.
        iterations: length of the training schedule.
        seed: seed of the split sampling.
    """

    def __init__(self, cfg: DensifyConfig, diameter: float, iterations: int, seed: int = 0):
        self.cfg = cfg
        self.diameter = diameter
        self.iterations = iterations
        self.grad_accum: torch.Tensor | None = None
        self.count: torch.Tensor | None = None
        self.gen = torch.Generator().manual_seed(seed)
        self.reset_steps = {int(f * iterations) for f in cfg.reset_opacity_at}

    def accumulate(self, means2d_grad: torch.Tensor, radii: torch.Tensor, width: int, height: int) -> None:
        """Add one view's gradient norms (pixels converted to NDC) for visible Gaussians."""
        n = means2d_grad.shape[0]
        if self.grad_accum is None or self.grad_accum.shape[0] != n:
            self.grad_accum = torch.zeros(n)
            self.count = torch.zeros(n)
        g = means2d_grad.detach() * torch.tensor([width / 2.0, height / 2.0])
        vis = radii > 0
        self.grad_accum[vis] += g[vis].norm(dim=-1)
        self.count[vis] += 1

    def step(self, it: int, model: GaussianModel, optimizer: torch.optim.Optimizer) -> dict[str, int]:
        """Densify/prune/reset at the scheduled iterations; returns counts of what happened."""
        c = self.cfg
        stats: dict[str, int] = {}
        if it in self.reset_steps:
            with torch.no_grad():
                model.opacity_logits.clamp_(max=math.log(0.01 / 0.99))
            _reset_state(optimizer, "opacity_logits")
            stats["reset"] = 1
        if not (c.start * self.iterations <= it <= c.stop * self.iterations) or it % c.every != 0 or it == 0:
            return stats
        if self.grad_accum is None:
            return stats
        with torch.no_grad():
            grads = self.grad_accum / self.count.clamp_min(1)
            big = model.scales.max(dim=1).values > c.percent_dense * self.diameter
            want = grads >= c.grad_threshold
            room = max(c.max_gaussians - model.num, 0)
            clone = want & ~big
            split = want & big
            # keep within budget: highest gradients first
            if int(clone.sum() + split.sum()) > room:
                order = torch.argsort(grads, descending=True)
                budget = torch.zeros_like(want)
                budget[order[:room]] = True
                clone &= budget
                split &= budget
            new_parts = []
            if clone.any():
                new_parts.append(model.select(clone).detach())
            if split.any():
                sub = model.select(split).detach()
                for _ in range(2):
                    part = sub.clone()
                    R = quat_to_rotmat(part.quats)
                    noise = torch.randn(part.num, 3, generator=self.gen) * part.scales
                    part.means = part.means + (R @ noise[..., None])[..., 0]
                    part.log_scales = part.log_scales - math.log(1.6)
                    new_parts.append(part)
            keep = ~split
            keep &= model.opacities >= c.prune_opacity
            keep &= model.scales.max(dim=1).values <= c.prune_scale * self.diameter
            _apply(model, optimizer, keep, new_parts)
        stats.update(cloned=int(clone.sum()), split=int(split.sum()), pruned=int((~keep).sum() - split.sum()), total=model.num)
        self.grad_accum = None
        self.count = None
        return stats


def _apply(model: GaussianModel, optimizer: torch.optim.Optimizer, keep: torch.Tensor, parts: list[GaussianModel]) -> None:
    """Replace every parameter by ``cat(old[keep], *parts)`` and remap the Adam moments."""
    n_new = sum(p.num for p in parts)
    for group in optimizer.param_groups:
        name = group["name"]
        old = group["params"][0]
        added = [getattr(p, name) for p in parts]
        new = torch.nn.Parameter(torch.cat([old.detach()[keep], *added], dim=0))
        state = optimizer.state.pop(old, None)
        if state:
            for key in ("exp_avg", "exp_avg_sq"):
                if key in state:
                    s = state[key]
                    state[key] = torch.cat([s[keep], torch.zeros((n_new, *s.shape[1:]), dtype=s.dtype)], dim=0)
            optimizer.state[new] = state
        group["params"][0] = new
        setattr(model, name, new)


def _reset_state(optimizer: torch.optim.Optimizer, name: str) -> None:
    for group in optimizer.param_groups:
        if group["name"] == name:
            st = optimizer.state.get(group["params"][0])
            if st:
                for key in ("exp_avg", "exp_avg_sq"):
                    if key in st:
                        st[key].zero_()
