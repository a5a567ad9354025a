"""The ``corrnet`` build stage: trains the object's correspondence network into the record."""

from __future__ import annotations

from typing import Any

import numpy as np

from pgpose.build import BuildContext, build_stage
from pgpose.correspondences.learned.config import CorrNetConfig
from pgpose.correspondences.learned.model import STATS_FILE, WEIGHTS_FILE
from pgpose.correspondences.learned.train import train_corrnet


@build_stage("corrnet", config=CorrNetConfig, order=20)
def corrnet_stage(ctx: BuildContext, cfg: CorrNetConfig) -> dict[str, Any]:
    """Train CorrNet from the record's Gaussians and the reference poses.

    Returns:
        ``{"corrnet.pt": weights, "corrnet.json": training statistics}``.
    """
    poses = np.stack([v.T_cam_obj.numpy() for v in ctx.views]).astype(np.float64)

    def progress(step: int, total: int, logs: dict[str, Any]) -> None:
        if ctx.progress is not None:
            ctx.progress("corrnet", step, total, logs)

    frames = ctx.obj.reference.frames
    refs = None
    if cfg.reference_crops > 0:
        refs = ([f.image() for f in frames], list(ctx.masks), np.stack([f.K for f in frames]))
    weights, stats = train_corrnet(ctx.gaussians, ctx.obj.box3d, poses, ctx.obj.symmetric, cfg, ctx.seed, progress,
                                   references=refs)
    return {WEIGHTS_FILE: weights, STATS_FILE: stats}
