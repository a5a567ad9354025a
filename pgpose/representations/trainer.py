"""The optimisation loop shared by vanilla 3DGS and planar GS.

:class:`GaussianTrainer` renders a random reference view per iteration over a random background
colour, minimises the photometric + silhouette loss plus any extra terms a caller adds (planar
GS adds ``L_norm`` and ``L_plane``), runs adaptive density control, and can save and restore
its complete state (model, Adam moments, RNG, step) so an interrupted build resumes exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch

from pgpose.config import cfg_field
from pgpose.render import rasterize
from pgpose.representations.densify import PARAM_NAMES, Densifier, DensifyConfig
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.losses import boundary_band as boundary_band_weights
from pgpose.representations.losses import photometric_loss
from pgpose.representations.views import TrainView

#: ``extra(model, out, view) -> (loss, logs)``: additional loss terms per iteration.
ExtraLoss = Callable[[GaussianModel, dict[str, torch.Tensor], TrainView], tuple[torch.Tensor, dict[str, float]]]


@dataclass
class OptimConfig:
    """Adam learning rates (paper: Adam, lr 1e-3, weight decay 1e-4 where it applies)."""

    lr_means: float = cfg_field(1e-3, "learning rate of the centres, times the object diameter (decays to 1% by the end)")
    lr_quats: float = cfg_field(1e-3, "learning rate of the rotation quaternions")
    lr_scales: float = cfg_field(5e-3, "learning rate of the log-scales")
    lr_opacity: float = cfg_field(5e-2, "learning rate of the opacity logits")
    lr_sh: float = cfg_field(2.5e-3, "learning rate of the SH coefficients (higher orders use 1/20)")
    weight_decay: float = cfg_field(1e-4, "L2 weight decay of the SH coefficients")


class GaussianTrainer:
    """Train a :class:`GaussianModel` on reference views.

    Args:
        model: the Gaussians to optimise (modified in place; parameters become leaves).
        views: training views.
        diameter: object diameter in metres (sets learning rates and densification sizes).
        iterations: number of optimisation steps of this schedule.
        optim: learning rates.
        densify: density control, or None for a fixed set of Gaussians.
        mask_weight: weight of the silhouette term.
        seed: seed of the view order and backgrounds.
        backend: rasterizer backend.
        extra: additional loss terms.
        photo_weight: weight of the photometric + silhouette loss.
        boundary_band: leave out this many pixels on each side of every mask's boundary from the
            photometric and silhouette terms (0: none), see
            :func:`~pgpose.representations.losses.boundary_band`.
    """

    def __init__(
        self,
        model: GaussianModel,
        views: Sequence[TrainView],
        diameter: float,
        iterations: int,
        optim: OptimConfig,
        densify: DensifyConfig | None,
        mask_weight: float = 1.0,
        seed: int = 0,
        backend: str = "auto",
        extra: ExtraLoss | None = None,
        photo_weight: float = 1.0,
        boundary_band: int = 0,
    ):
        self.model = model
        self.views = list(views)
        self.diameter = float(diameter)
        self.iterations = int(iterations)
        self.cfg = optim
        self.mask_weight = mask_weight
        self.backend = backend
        self.extra = extra
        self.photo_weight = photo_weight
        self.band_weights = [boundary_band_weights(v.mask, boundary_band) for v in self.views] if boundary_band > 0 else None
        self.step_idx = 0
        self.gen = torch.Generator().manual_seed(seed)
        self.densifier = Densifier(densify, diameter, iterations, seed) if densify is not None else None
        for name in PARAM_NAMES:
            setattr(model, name, torch.nn.Parameter(getattr(model, name).detach().clone()))
        self.optimizer = torch.optim.Adam(self._groups(), eps=1e-15)
        self.history: list[dict[str, float]] = []

    def _groups(self) -> list[dict[str, Any]]:
        c = self.cfg
        return [
            {"name": "means", "params": [self.model.means], "lr": c.lr_means * self.diameter},
            {"name": "quats", "params": [self.model.quats], "lr": c.lr_quats},
            {"name": "log_scales", "params": [self.model.log_scales], "lr": c.lr_scales},
            {"name": "opacity_logits", "params": [self.model.opacity_logits], "lr": c.lr_opacity},
            {"name": "sh", "params": [self.model.sh], "lr": c.lr_sh, "weight_decay": c.weight_decay},
        ]

    def _set_lr(self) -> None:
        t = self.step_idx / max(self.iterations, 1)
        lr = self.cfg.lr_means * self.diameter * math.exp(math.log(0.01) * t)
        for g in self.optimizer.param_groups:
            if g["name"] == "means":
                g["lr"] = lr

    def render(self, view: TrainView, background: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Render the current model into ``view``'s camera."""
        m = self.model
        return rasterize(
            m.means, m.quats, m.scales, m.opacities, m.sh, view.K, view.T_cam_obj, view.width, view.height,
            background=background, backend=self.backend,
        )

    def step(self) -> dict[str, float]:
        """One optimisation step; returns the logged loss terms."""
        self._set_lr()
        vi = int(torch.randint(len(self.views), (1,), generator=self.gen))
        view = self.views[vi]
        bg = torch.rand(3, generator=self.gen)
        out = self.render(view, bg)
        if out["means2d"].requires_grad:
            out["means2d"].retain_grad()
        weights = self.band_weights[vi] if self.band_weights is not None else None
        photo = photometric_loss(out["rgb"], out["alpha"], view.image, view.mask, bg, self.mask_weight, weights)
        loss = self.photo_weight * photo
        logs = {"photo": float(photo.detach())}
        if self.extra is not None:
            extra_loss, extra_logs = self.extra(self.model, out, view)
            loss = loss + extra_loss
            logs.update(extra_logs)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.densifier is not None and out["means2d"].grad is not None:
            self.densifier.accumulate(out["means2d"].grad, out["radii"], view.width, view.height)
        self.optimizer.step()
        with torch.no_grad():  # keep quaternions well conditioned
            self.model.quats /= self.model.quats.norm(dim=1, keepdim=True).clamp_min(1e-12)
        self.step_idx += 1
        if self.densifier is not None:
            logs.update(self.densifier.step(self.step_idx, self.model, self.optimizer))
        logs["loss"] = float(loss.detach())
        logs["gaussians"] = float(self.model.num)
        self.history.append(logs)
        return logs

    def run(self, callback: Callable[[int, dict[str, float]], None] | None = None) -> GaussianModel:
        """Run the remaining steps of the schedule; ``callback(step, logs)`` after each."""
        while self.step_idx < self.iterations:
            logs = self.step()
            if callback is not None:
                callback(self.step_idx, logs)
        return self.model

    # -- resumable state ---------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue this schedule exactly."""
        return {
            "step": self.step_idx,
            "model": {k: v.detach().clone() for k, v in self.model.tensors().items()},
            "optimizer": self.optimizer.state_dict(),
            "gen": self.gen.get_state(),
            "densifier_gen": self.densifier.gen.get_state() if self.densifier else None,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output (the model may have a different size)."""
        for name in PARAM_NAMES:
            setattr(self.model, name, torch.nn.Parameter(state["model"][name].clone()))
        self.optimizer = torch.optim.Adam(self._groups(), eps=1e-15)
        self.optimizer.load_state_dict(state["optimizer"])
        self.step_idx = int(state["step"])
        self.gen.set_state(state["gen"])
        if self.densifier is not None and state.get("densifier_gen") is not None:
            self.densifier.gen.set_state(state["densifier_gen"])
