"""Configuration of the per-object correspondence network (build stage ``corrnet``)."""

from __future__ import annotations

from dataclasses import dataclass

from pgpose.config import cfg_field
from pgpose.errors import ConfigError


@dataclass
class CorrNetConfig:
    """CorrNet training at build time (data synthesis, network, optimiser, budget)."""

    size: int = cfg_field(128, "network input side in pixels (multiple of 16); crops are resized to it")
    width: int = cfg_field(16, "U-Net channels at the first level (16 -> ~0.39M parameters, 24 -> ~0.87M)")
    bank_views: int = cfg_field(400, "poses pre-rendered from the Gaussians (rgb, alpha, coordinates, normals)")
    reference_crops: int = cfg_field(4, "jittered crops cut from each real reference frame into the bank, with targets "
                                        "rendered from the Gaussians (0: renders only)")
    pool_size: int = cfg_field(256, "background tiles (bundled photos, dead-leaves clutter, procedural textures)")
    clutter_fraction: float = cfg_field(0.25, "share of the background tiles that are dead-leaves clutter (discs and "
                                              "polygons of power-law sizes, 30 % of them in the object's own colours); "
                                              "the photos take 0.6, procedural textures the rest")
    iterations: int = cfg_field(1300, "training iterations (Adam steps; ~0.17-0.2 s each on 2 idle cores in bfloat16, "
                                      "~0.2-0.3 s in float32)")
    members: int | str = cfg_field("auto", "networks trained side by side on the same crops from different initial "
                                          "weights, their predictions combined at inference (an ensemble, see "
                                          "pgpose.correspondences.learned.ensemble: 2 raised the PnP initial poses "
                                          "by 4-7 points where both train all their steps); each adds its forward "
                                          "and backward passes to every step and one network pass per query crop; "
                                          "auto: 2 where the training runs in bfloat16 (~1.8x the float32 speed, "
                                          "so the pair's 1300 steps fit max_seconds), else 1 (in float32 on a "
                                          "2-core CPU a pair gets 630-810 of its 1300 steps inside the cap and comes out "
                                          "worse than one network); the resolved count is in corrnet.json")
    batch_size: int = cfg_field(16, "crops per iteration")
    lr: float = cfg_field(1e-3, "Adam learning rate (cosine-decayed to 5% over the iterations, or over max_seconds "
                                "where the time runs out first)")
    weight_decay: float = cfg_field(1e-4, "Adam weight decay")
    max_seconds: float = cfg_field(330.0, "wall-clock cap of the training loop (0 = none); the learning rate decays "
                                          "by steps or by this time, whichever is further along, so a machine too slow "
                                          "for the planned steps ends annealed on fewer (and its weights then depend "
                                          "on its speed: corrnet.json's time_scheduled_steps > 0)")
    threads: int = cfg_field(2, "torch threads while training (2: 1.85x the steps per second of 1 on an idle 2-core "
                                  "machine; results are reproducible for a fixed value)")
    cone_deg: float = cfg_field(25.0, "training views lie within this angle of a reference viewing direction")
    roll_deg: float = cfg_field(15.0, "random in-plane rotation range (+-) on top of the reference roll")
    small_fraction: float = cfg_field(0.1, "fraction of zoomed-out views (object 12-45% of the crop) for localisation")
    relight_p: float = cfg_field(0.8, "probability of relighting a crop with random lights on the rendered normals")
    occlude_p: float = cfg_field(0.35, "probability of a random occluder over the object")
    augment: float = cfg_field(1.0, "strength of the photometric augmentation (0 = none)")
    sym_steps: int = cfg_field(36, "rotations about the symmetry axis in the min-over-symmetries loss")
    val_views: int = cfg_field(32, "held-out synthetic crops for the reported validation mask IoU")
    backend: str = cfg_field("cpu", "rasterizer backend of the bank renders")
    precision: str = cfg_field("auto", "network arithmetic while training: float32, bfloat16 (autocast; ~1.8x faster "
                                       "where the CPU has native bfloat16) or auto (bfloat16 exactly there); "
                                       "the resolved value is in corrnet.json and decides the weights")


#: ``corrnet.members="auto"``: networks trained where the training runs in bfloat16, and in float32.
AUTO_MEMBERS = {"bfloat16": 2, "float32": 1}


def resolve_members(members: int | str, precision: str) -> int:
    """The number of networks to train for ``corrnet.members`` at a resolved ``precision``.

    Args:
        members: a positive count, or ``"auto"`` (:data:`AUTO_MEMBERS`: two networks where
            bfloat16 makes the pair's steps fit the time budget, one in float32).
        precision: ``"float32"`` or ``"bfloat16"`` (as resolved by
            :func:`~pgpose.correspondences.learned.precision.resolve_precision`).

    Raises:
        ConfigError: ``members`` is neither ``"auto"`` nor a count of at least 1.
    """
    if isinstance(members, str):
        if members.strip().lower() == "auto":
            return AUTO_MEMBERS[precision]
        try:
            members = int(members)
        except ValueError:
            raise ConfigError(f"corrnet.members must be 'auto' or a count of at least 1, got {members!r}") from None
    if isinstance(members, bool) or not isinstance(members, int) or members < 1:
        raise ConfigError(f"corrnet.members must be 'auto' or a count of at least 1, got {members!r}")
    return members
