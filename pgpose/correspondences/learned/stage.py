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


def training_stats(record_dir: str | Path) -> dict[str, Any] | None:
    """The record's ``corrnet.json`` (training statistics), None where the record has none."""
    stats_file = Path(record_dir) / STATS_FILE
    return json.loads(stats_file.read_text()) if stats_file.is_file() else None


def training_summary(record_dir: str | Path) -> str | None:
    """One line on the record's correspondence networks (how many, precision, steps, rate,
    validation error), or None for a record without them."""
    stats = training_stats(record_dir)
    if stats is None:
        return None
    members = int(stats.get("members", 1))
    return (f"correspondence network{'s' if members > 1 else ''}: {members} ({stats.get('precision', 'float32')}), "
            f"{stats.get('iterations')} of {stats.get('iterations_planned')} steps at "
            f"{stats.get('iterations_per_second', 0):.1f} steps/s, validation coordinate L1 "
            f"{stats.get('val_coord_l1', float('nan')):.3f}, mask IoU {stats.get('val_mask_iou', float('nan')):.2f}")


def early_stop_note(record_dir: str | Path) -> str | None:
    """A warning when the record's network training ran into its wall-clock cap (its learning
    rate decayed by time, or it stopped early), else None (also None for a record without the
    network)."""
    stats = training_stats(record_dir)
    if stats is None or not (stats.get("stopped_early") or stats.get("time_scheduled_steps")):
        return None
    members = int(stats.get("members", 1))
    what = "correspondence network" if members == 1 else f"{members} correspondence networks"
    fewer = (f"; --set corrnet.members=1 trains one network instead of {members}, each step about {members} times as fast"
             if members > 1 else "")
    return (f"the {what} ran into the wall-clock cap (corrnet.max_seconds): the learning rate "
            f"decayed by time, not by steps, and training took {stats.get('iterations')} of "
            f"{stats.get('iterations_planned')} steps "
            f"({stats.get('iterations_per_second', 0):.1f} steps/s; is the machine busy?): the weights depend on this "
            f"machine's speed and load, and another build with the same seed may differ. "
            f"--set corrnet.max_seconds=0 trains every step{fewer}.")
