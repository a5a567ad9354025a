"""Train CorrNet for one object from its Gaussians (the ``corrnet`` build stage's work)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from pgpose import config as _config
from pgpose.correspondences.learned.augment import background_pool, make_batch, object_palette
from pgpose.correspondences.learned.bank import (
    RenderBank,
    concat_banks,
    reference_bank,
    render_bank,
    sample_views,
)
from pgpose.correspondences.learned.config import CorrNetConfig, resolve_members
from pgpose.correspondences.learned.ensemble import ALIGN_STEPS, combine_outputs
from pgpose.correspondences.learned.losses import coord_loss, downsample_targets, mask_loss
from pgpose.correspondences.learned.network import DIVISOR, STRIDE, CorrNet, num_parameters
from pgpose.correspondences.learned.precision import autocast, resolve_precision
from pgpose.correspondences.learned.symmetry import axis_rotations, box_frame, symmetry_axis
from pgpose.errors import ConfigError
from pgpose.representations.gaussians import GaussianModel

#: Version of the ``corrnet.pt`` layout.
WEIGHTS_VERSION = 1


def _check(cfg: CorrNetConfig) -> None:
    if cfg.size % DIVISOR or cfg.size < DIVISOR:
        raise ConfigError(f"corrnet.size must be a positive multiple of {DIVISOR}, got {cfg.size}")
    for name in ("bank_views", "iterations", "batch_size", "pool_size", "threads", "sym_steps", "width"):
        if getattr(cfg, name) < 1:
            raise ConfigError(f"corrnet.{name} must be at least 1, got {getattr(cfg, name)}")
    if not 0.0 <= cfg.clutter_fraction <= 0.4:
        raise ConfigError(f"corrnet.clutter_fraction must lie in [0, 0.4] (photos take 0.6 of the background tiles), "
                          f"got {cfg.clutter_fraction}")


def _mask_iou(logits: torch.Tensor, target: torch.Tensor) -> float:
    p = logits > 0
    t = target > 0.5
    return float(((p & t).sum((1, 2)).float() / (p | t).sum((1, 2)).clamp_min(1).float()).mean())


def _state(net: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.clone().contiguous() for k, v in net.state_dict().items()}


def _validate(nets: list[CorrNet], val: dict[str, torch.Tensor], rots: torch.Tensor | None, scale: torch.Tensor,
              axis: int) -> dict[str, Any]:
    """Validation mask IoU and coordinate L1 of the (combined) networks on held-out crops; with
    several members also each member's L1 (``val_member_coord_l1``)."""
    vm, vc, vv = downsample_targets(val["mask"], val["coords"], STRIDE)
    image = val["image"].contiguous(memory_format=torch.channels_last)
    outs = []
    with torch.no_grad():
        for n in nets:
            n.eval()
            outs.append(n(image))
    member_l1 = [float(coord_loss(o["coords"], o["log_scale"], vc, vv, rots, scale)[1]) for o in outs]
    if len(outs) == 1:
        return {"val_mask_iou": _mask_iou(outs[0]["mask"], vm), "val_coord_l1": member_l1[0]}
    align = axis_rotations(axis, ALIGN_STEPS) if rots is not None else None
    logit, coords, log_scale = [], [], []
    for i in range(image.shape[0]):
        p, c, s = combine_outputs(outs, i, align, scale)
        logit.append(torch.logit(p.clamp(1e-6, 1 - 1e-6)))
        coords.append(c)
        log_scale.append(s)
    l1 = float(coord_loss(torch.stack(coords), torch.stack(log_scale), vc, vv, rots, scale)[1])
    return {"val_mask_iou": _mask_iou(torch.stack(logit), vm), "val_coord_l1": l1, "val_member_coord_l1": member_l1}


def schedule_progress(step: int, planned: int, elapsed: float, max_seconds: float, slack: float = 0.05) -> float:
    """How far training has come, in [0, 1]: by steps or, under a time cap, by time, whichever
    is further.

    The learning rate follows this share (:func:`cosine_factor`), so a machine too slow for
    ``planned`` steps within ``max_seconds`` still ends with the rate decayed, on fewer steps,
    instead of being cut off at a high rate. The time share counts only once it runs ahead of
    the steps by more than ``slack`` of the budget (it starts after the first ``slack *
    max_seconds`` seconds and reaches 1 at the cap), so on a machine fast enough for the plan the
    schedule depends on the step alone, and the weights on the seed alone, whatever the
    jitter of the first steps.

    Args:
        step: Adam steps taken so far.
        planned: the planned number of steps (> 0).
        elapsed: seconds since the training loop began.
        max_seconds: the loop's wall-clock cap (0: none).
        slack: share of the budget the time must run ahead by before it sets the schedule.
    """
    done = step / planned
    if max_seconds > 0:
        done = max(done, (elapsed / max_seconds - slack) / (1.0 - slack))
    return min(done, 1.0)


def cosine_factor(done: float) -> float:
    """Learning-rate factor at training share ``done``: cosine from 1 down to 0.05."""
    return 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(max(done, 0.0), 1.0)))


def train_corrnet(
    gaussians: GaussianModel,
    box3d: np.ndarray,
    ref_poses: np.ndarray,
    symmetric: bool,
    cfg: CorrNetConfig | None = None,
    seed: int = 0,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
    bank: RenderBank | None = None,
    references: tuple[list[np.ndarray], list[np.ndarray], np.ndarray] | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Synthesise training crops from the Gaussians and train CorrNet.

    Args:
        gaussians: the object's Gaussians (object frame).
        box3d: (8, 3) object box corners (coordinate normalisation, symmetry axis).
        ref_poses: (V, 4, 4) reference ``T_cam_obj`` (viewpoint and distance ranges).
        symmetric: use the min-over-symmetries loss (see :mod:`.symmetry` for the axis rule).
        cfg: training configuration.
        seed: seed of every random choice (same seed, ``cfg.threads`` and resolved
            ``cfg.precision`` and ``cfg.members`` -> same weights).
        progress: ``(step, total, logs)`` callback; steps count bank renders then iterations.
        bank: a pre-rendered bank to reuse (else rendered here).
        references: ``(images, masks, K (V, 3, 3))`` of the real reference frames, whose poses
            are ``ref_poses``: ``cfg.reference_crops`` jittered crops of each join a bank
            rendered here (:func:`~.bank.reference_bank`).

    Returns:
        ``(weights, stats)``: the ``corrnet.pt`` content (the first network's state dict, with
        more than one member (``cfg.members``, resolved by
        :func:`~.config.resolve_members`) the others' as ``members``, config, normalisation, symmetry) and
        JSON-friendly training statistics (``parameters`` per network; ``val_coord_l1`` of the
        combined networks, with ``val_member_coord_l1`` each one's).
    """
    cfg = cfg or CorrNetConfig()
    _check(cfg)
    precision = resolve_precision(cfg.precision)
    members = resolve_members(cfg.members, precision)
    centre, extent = box_frame(box3d)
    half = extent / 2
    axis = symmetry_axis(box3d) if symmetric else -1
    n_ref = len(references[0]) * cfg.reference_crops if references is not None and bank is None else 0
    total = (0 if bank is not None else cfg.bank_views + n_ref) + cfg.iterations
    t_start = time.perf_counter()
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            rng = np.random.default_rng([seed, 20])
            if bank is None:
                K, T = sample_views(ref_poses, box3d, cfg.bank_views, cfg.size, rng, cone_deg=cfg.cone_deg,
                                    roll_deg=cfg.roll_deg, small_fraction=cfg.small_fraction)
                bank = render_bank(gaussians, box3d, K, T, cfg.size, backend=cfg.backend,
                                   progress=(lambda k, n: progress(k, total, {"phase": "render"})) if progress else None)
                if n_ref:
                    images, masks, Kr = references
                    real = reference_bank(gaussians, box3d, images, masks, np.asarray(Kr, np.float64), ref_poses,
                                          cfg.reference_crops, cfg.size, np.random.default_rng([seed, 22]),
                                          roll_deg=cfg.roll_deg, backend=cfg.backend,
                                          progress=(lambda k, n: progress(cfg.bank_views + k, total, {"phase": "crops"}))
                                          if progress else None)
                    bank = concat_banks(bank, real)
            t_bank = time.perf_counter() - t_start
            torch.set_num_threads(cfg.threads)  # the rasterizer's numba/OpenMP pool may have changed it
            palette = object_palette(bank, np.random.default_rng([seed, 23])) if cfg.clutter_fraction > 0 else None
            pool = background_pool(cfg.size, cfg.pool_size, rng, clutter_fraction=cfg.clutter_fraction, palette=palette)
            vrng = np.random.default_rng([seed, 21])
            val = make_batch(bank, vrng.integers(len(bank), size=cfg.val_views), pool, vrng,
                             relight_p=1.0, occlude_p=cfg.occlude_p, strength=cfg.augment)
            nets = [CorrNet(cfg.width).to(memory_format=torch.channels_last)]
            for k in range(1, members):  # further members: their own initial weights, the same crops
                with torch.random.fork_rng(devices=[]):
                    torch.manual_seed(int(np.random.default_rng([seed, 24, k]).integers(2**31)))
                    nets.append(CorrNet(cfg.width).to(memory_format=torch.channels_last))
            opts = [torch.optim.Adam(n.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay) for n in nets]
            rots = axis_rotations(axis, cfg.sym_steps) if symmetric else None
            scale = torch.tensor(half, dtype=torch.float32)
            for n in nets:
                n.train()
            t_loop = time.perf_counter()
            logs: dict[str, float] = {}
            it = timed_steps = 0
            for it in range(1, cfg.iterations + 1):
                done = schedule_progress(it - 1, cfg.iterations, time.perf_counter() - t_loop, cfg.max_seconds)
                timed_steps += done > (it - 1) / cfg.iterations
                b = make_batch(bank, rng.integers(len(bank), size=cfg.batch_size), pool, rng,
                               relight_p=cfg.relight_p, occlude_p=cfg.occlude_p, strength=cfg.augment)
                mask, coords, valid = downsample_targets(b["mask"], b["coords"], STRIDE)
                image = b["image"].contiguous(memory_format=torch.channels_last)
                lr = cfg.lr * cosine_factor(done)
                for k, (net, opt) in enumerate(zip(nets, opts)):
                    for group in opt.param_groups:
                        group["lr"] = lr
                    with autocast(precision):
                        out = net(image)
                    out = {key: v.float() for key, v in out.items()}
                    lm = mask_loss(out["mask"], mask)
                    lc, l1 = coord_loss(out["coords"], out["log_scale"], coords, valid, rots, scale)
                    loss = lm + lc
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    if k == 0:
                        logs = {"loss": float(loss.detach()), "mask": float(lm.detach()), "coord_l1": float(l1)}
                if progress is not None:
                    progress(total - cfg.iterations + it, total, logs)
                if cfg.max_seconds > 0 and time.perf_counter() - t_loop > cfg.max_seconds:
                    break
            loop_s = time.perf_counter() - t_loop
            val_stats = _validate(nets, val, rots, scale, axis)
    finally:
        torch.set_num_threads(threads)
    nets = [n.to(memory_format=torch.contiguous_format) for n in nets]
    net = nets[0]
    weights = {
        "version": WEIGHTS_VERSION,
        "state_dict": _state(net),
        "config": _config.to_dict(cfg),
        "centre": [float(x) for x in centre],
        "half_extent": [float(x) for x in half],
        "symmetric": bool(symmetric),
        "axis": int(axis),
    }
    if len(nets) > 1:
        weights["members"] = [_state(n) for n in nets[1:]]
    stats = {
        "iterations": it,
        "iterations_planned": cfg.iterations,
        "seconds": time.perf_counter() - t_start,
        "bank_seconds": t_bank,
        "loop_seconds": loop_s,
        "iterations_per_second": it / max(loop_s, 1e-9),
        "parameters": num_parameters(net),
        "members": len(nets),
        "final": logs,
        **val_stats,
        "stopped_early": it < cfg.iterations,
        "time_scheduled_steps": int(timed_steps),
        "precision": precision,
        "bank_entries": len(bank),
        "reference_entries": n_ref,
    }
    return weights, stats
