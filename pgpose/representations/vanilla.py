"""Vanilla 3D Gaussian splatting of an object (the ``no-planar`` ablation, GS-Pose style).

Initial Gaussians sit on the surface of the visual hull carved in the object box by the
reference masks; they are trained with the masked photometric L2 + silhouette loss, adaptive
density control and Adam.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pgpose.config import cfg_field
from pgpose.registry import register
from pgpose.representations.base import Checkpointer, FitResult, NoCheckpoints, Progress
from pgpose.representations.densify import DensifyConfig
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.hull import hull_surface_points
from pgpose.representations.trainer import GaussianTrainer, OptimConfig
from pgpose.representations.views import TrainView, resize_views


@dataclass
class VanillaConfig:
    """Vanilla 3DGS training of an object."""

    iterations: int = cfg_field(1500, "optimisation steps")
    train_size: int = cfg_field(128, "training resolution: longer image side in pixels")
    init_points: int = cfg_field(4000, "initial Gaussians on the visual-hull surface")
    hull_resolution: int = cfg_field(64, "voxels along the longest box side for the visual hull")
    hull_vote: float = cfg_field(0.9, "fraction of views whose mask must contain a hull voxel")
    sh_degree: int = cfg_field(1, "spherical-harmonics degree of the colours (0..3)")
    mask_weight: float = cfg_field(1.0, "weight of the silhouette term (rendered alpha vs mask)")
    optim: OptimConfig = cfg_field(OptimConfig(), "Adam learning rates")
    densify: DensifyConfig = cfg_field(DensifyConfig(), "adaptive density control")
    checkpoint_every: int = cfg_field(250, "save a resumable checkpoint every this many steps")
    backend: str = cfg_field("auto", "rasterizer backend used for training")

    def view_size(self) -> int:
        """Longer image side, in pixels, of the views the build hands to ``fit``."""
        return self.train_size


def init_gaussians(cfg: VanillaConfig, views: Sequence[TrainView], box3d: np.ndarray, seed: int) -> GaussianModel:
    """Gaussians on the visual-hull surface with colours from the views."""
    pts, cols = hull_surface_points(box3d, views, cfg.init_points, seed, cfg.hull_resolution, cfg.hull_vote)
    return GaussianModel.from_points(pts, cols, sh_degree=cfg.sh_degree)


def train_stage(
    name: str,
    model: GaussianModel,
    views: Sequence[TrainView],
    diameter: float,
    iterations: int,
    cfg: VanillaConfig,
    seed: int,
    checkpoints: Checkpointer,
    progress: Progress | None,
    densify: bool = True,
    extra=None,
    photo_weight: float = 1.0,
    boundary_band: int = 0,
) -> tuple[GaussianModel, list[dict[str, float]]]:
    """Train one resumable stage: restores ``name`` from ``checkpoints`` if present.

    ``boundary_band``: pixels left out on each side of the masks' boundaries (see
    :class:`~pgpose.representations.trainer.GaussianTrainer`).

    Returns:
        The trained model and its per-step logs.
    """
    trainer = GaussianTrainer(
        model, views, diameter, iterations, cfg.optim, cfg.densify if densify else None,
        cfg.mask_weight, seed, cfg.backend, extra, photo_weight, boundary_band,
    )
    if checkpoints.has_checkpoint(name):
        trainer.load_state_dict(checkpoints.load_checkpoint(name))

    def on_step(step: int, logs: dict[str, float]) -> None:
        if progress is not None:
            progress(name, step, iterations, logs)
        if step % cfg.checkpoint_every == 0 and step < iterations:
            checkpoints.save_checkpoint(name, trainer.state_dict())

    trainer.run(on_step)
    checkpoints.save_checkpoint(name, trainer.state_dict())
    return trainer.model.detach(), trainer.history


@register("representation", "vanilla", config=VanillaConfig)
class VanillaGS:
    """Vanilla 3DGS: photometric + silhouette loss only (w/o planar priors)."""

    def __init__(self, cfg: VanillaConfig):
        self.cfg = cfg

    def fit(
        self,
        views: Sequence[TrainView],
        box3d: np.ndarray,
        diameter: float,
        seed: int = 0,
        progress: Progress | None = None,
        checkpoints: Checkpointer | None = None,
    ) -> FitResult:
        """Train on ``views`` (resized to ``cfg.train_size`` where they are not).

        Args:
            views: reference views with masks.
            box3d: (8, 3) object box, for the initial points.
            diameter: object diameter in metres.
            seed: seed of initialisation and training.
            progress: progress callback.
            checkpoints: where resumable stage states go.
        """
        ck = checkpoints or NoCheckpoints()
        views = resize_views(views, self.cfg.train_size)
        model = init_gaussians(self.cfg, views, box3d, seed)
        model, hist = train_stage("vanilla", model, views, diameter, self.cfg.iterations, self.cfg, seed, ck, progress)
        return FitResult(model, None, {"final_photo": hist[-1]["photo"] if hist else None, "gaussians": model.num})
