"""The ``corrnet`` build stage: trains the object's correspondence network into the record."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pgpose.build import BuildContext, build_stage
from pgpose.correspondences.learned.config import CorrNetConfig
from pgpose.correspondences.learned.model import STATS_FILE, WEIGHTS_FILE
from pgpose.correspondences.learned.train import train_corrnet


def reference_inputs(obj: Any, masks: Any) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """``(images, masks, Ks (N, 3, 3))`` of ``obj``'s reference frames: the ``references`` that
    :func:`train_corrnet` crops into its bank."""
    frames = obj.reference.frames
    return [f.image() for f in frames], list(masks), np.stack([f.K for f in frames])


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

    refs = reference_inputs(ctx.obj, ctx.masks) if cfg.reference_crops > 0 else None
    weights, stats = train_corrnet(ctx.gaussians, ctx.obj.box3d, poses, ctx.obj.symmetric, cfg, ctx.seed, progress,
                                   references=refs)
    return {WEIGHTS_FILE: weights, STATS_FILE: stats}


def early_stop_note(record_dir: str | Path) -> str | None:
    """A warning when the record's network training ran into its wall-clock cap (its learning
    rate decayed by time, or it stopped early), else None (also None for a record without the
    network)."""
    stats_file = Path(record_dir) / STATS_FILE
    if not stats_file.is_file():
        return None
    stats = json.loads(stats_file.read_text())
    if not stats.get("stopped_early") and not stats.get("time_scheduled_steps"):
        return None
    return (f"the correspondence network ran into its wall-clock cap (corrnet.max_seconds): its learning rate "
            f"decayed by time, not by steps, and it trained {stats.get('iterations')} of "
            f"{stats.get('iterations_planned')} steps "
            f"({stats.get('iterations_per_second', 0):.1f} steps/s; is the machine busy?): its weights depend on this "
            f"machine's speed and load, and another build with the same seed may differ. "
            f"--set corrnet.max_seconds=0 trains every step.")
