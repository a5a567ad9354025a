"""Settings of the pose pipeline (variant slot ``pipeline``), so ``--set pipeline.KEY=VALUE`` tunes them.

The pipeline itself is not interchangeable; what it does between the components (how it crops,
how it segments a query without a given mask, how it chooses among refined hypotheses, the mask
rounds and the flip check) is configured here, and the settings travel with the resolved variant
(``variant.json`` next to every result), e.g.
``pgpose eval --data D --set pipeline.mask_rounds=0 --set pipeline.query.prior_weight=0``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from pgpose.config import cfg_field
from pgpose.correspondences.learned.segmenter import LearnedSegmenterConfig
from pgpose.errors import ConfigError
from pgpose.registry import register

#: When the pipeline ranks refined hypotheses (``PipelineConfig.hypothesis_stage``).
HYPOTHESIS_STAGES = ("fine", "coarse")
#: How the initial pose's silhouette re-segments the query (``PipelineConfig.init_mask_mode``).
INIT_MASK_MODES = ("grabcut", "clip")


@dataclass
class PipelineConfig:
    """What :class:`~pgpose.pose.PosePipeline` does between its components."""

    working_size: int = cfg_field(128, "side of the square working crop in pixels")
    margin: float = cfg_field(0.15, "margin around the object's box on each side of the working crop, as a "
                                    "fraction of its longer side")
    hypothesis_agreement: float = cfg_field(1.0, "where the initialiser had correspondences, the refined hypothesis "
                                                 "with the lowest loss * (1 - this * agreement) wins, agreement being "
                                                 "the share of the correspondences its refined pose explains (0: the "
                                                 "rule of hypothesis_tolerance)")
    hypothesis_relit_weight: float = cfg_field(1.0, "each refined hypothesis's loss is weighed by (1 + this * its "
                                                    "relit score) before the ranking, so a pose whose render the crop's "
                                                    "shading contradicts under any light ranks lower (0: off; "
                                                    "default-profile records, refined ADD(S): ablation 83.3 -> 84.2 %, "
                                                    "held-out 80.8 % unchanged, at 1 and at 3)")
    hypothesis_stage: str = cfg_field("coarse", "'coarse': hypotheses are ranked after the refiner's coarse stages and "
                                                "the winner alone is refined at the fine stage (refiners taking "
                                                "part=...; others refine every hypothesis fully); 'fine': every "
                                                "hypothesis is refined through all stages, then ranked (refined ADD(S), "
                                                "default-profile ablation + demo objects: fine 82.5 + 90.6 %, coarse "
                                                "83.3 + 90.6 %, init + refine 0.83x)")
    hypothesis_tolerance: float = cfg_field(0.3, "without correspondences, hypotheses whose refined loss is within "
                                                 "this fraction of the lowest are ranked by edge agreement")
    mask_rounds: int = cfg_field(1, "where the pipeline segmented the query itself: re-segment the crop this many "
                                    "times with the refined pose's silhouette as the GrabCut prior and refine again "
                                    "(a refiner taking again=True runs only its fine stage; a given mask is trusted; "
                                    "0: the first mask stands; refined ADD(S), default-profile ablation objects + "
                                    "demo objects: 0 rounds 80.8 + 87.5 %, 1 round 80.8 + 90.6 %, 2 rounds 80.8 + "
                                    "90.6 % at 11 % more time per frame than 1)")
    init_mask_agreement: float = cfg_field(0.7, "where the pipeline segmented the query itself, refines, and the "
                                                "initial pose explains at least this share of the correspondences, the crop is "
                                                "re-segmented with that pose's silhouette before the refinement, so a "
                                                "mask that ran into the background does not pull the refiner off a "
                                                "right initial pose (0: off; refined ADD(S), default-profile EPYC "
                                                "records, ablation / held-out objects: off 83.3 / 80.0 %, 0.7 "
                                                "85.8 / 80.0 %, 0.8 85.0 % ablation)")
    init_mask_mode: str = cfg_field("grabcut", "'grabcut': GrabCut with the silhouette as the prior, as the mask rounds "
                                               "(band init_mask_band); 'clip': the mask cut to the silhouette dilated "
                                               "by init_mask_band, nothing added (same records: 84.2 / 80.0 %)")
    init_mask_band: int = cfg_field(6, "width in working-crop pixels of the uncertain band around the initial pose's "
                                       "silhouette in that re-segmentation (GrabCut at 4: 83.3 % ablation)")
    flip_check: float = cfg_field(1.0, "relit score (the share of the crop's appearance the render cannot explain "
                                       "under any directional light) above which a refined pose is compared with its "
                                       "near-symmetric turns (1 or more: never, the default: at 0.3 it turned 2 "
                                       "of the 240 frames of the default-profile EPYC records, both right poses, "
                                       "the held-out wedge's top views, and none the other way; refined ADD(S) "
                                       "ablation / held-out 85.8 / 80.0 % at 0.3, 85.8 / 81.7 % off)")
    flip_margin: float = cfg_field(0.15, "a turn is refined, and kept, only where its relit score is lower by this")
    flip_tolerance: float = cfg_field(0.3, "a kept turn's refined loss may exceed the pose's by at most this fraction")
    spin_step_deg: float = cfg_field(15.0, "where the object's shape has a spin axis (a surface of revolution but for "
                                           "a part, as a mug's handle; see pgpose.initializers.spin), turns of the "
                                           "refined pose about it in steps of this many degrees are scored by "
                                           "silhouette IoU with the query mask (0: off)")
    spin_shift_px: int = cfg_field(6, "each turn is scored at the image shift (up to this many pixels of the working "
                                      "crop each way) that fits the mask best, since a pose fitted with the part in "
                                      "the wrong place has moved its body to make up for it (0: unshifted)")
    spin_fine_only: bool = cfg_field(False, "refine the turn at the fine stage only (a refiner taking again=True), as "
                                            "the mask rounds do: mug frames 3.6 -> 3.0 s, held-out mug 66.7 -> 63.3 %")
    spin_min_turn_deg: float = cfg_field(30.0, "turns closer than this to the refined pose are in its own basin")
    spin_margin: float = cfg_field(0.03, "the best turn (a local maximum of the shifted IoU) is refined where its IoU "
                                         "is at most this below the pose's (the refinement corrects what the shift "
                                         "cannot: depth, tilt)")
    spin_gain: float = cfg_field(0.01, "the refined turn is kept where its silhouette IoU is higher by at least this "
                                       "and its refined loss lower (the loss alone, with its photometric term under "
                                       "another light, also took turns that fit the outline worse)")
    spin_relit_margin: float = cfg_field(0.2, "the kept turn's relit score may exceed the pose's by at most this (a "
                                              "part turned in front of the body fits the outline as well as one "
                                              "behind it, its shading does not; 1 or more: not checked). Measured "
                                              "rises: right turns +0.07-0.18, wrong ones +0.25-0.27 (and one wrong "
                                              "+0.11 that no margin stops); 0.15 turned away held-out mug frame 29")
    spin_min_chamfer: float = cfg_field(0.015, "a spin axis whose turns map the points closer than this onto themselves "
                                               "is a symmetry (a bottle, 0.010): its turns look alike and are not "
                                               "searched")
    spin_max_chamfer: float = cfg_field(0.04, "the points turned about a spin axis by 45-180 degrees must lie within "
                                              "this fraction of the diameter of themselves (mean nearest-neighbour "
                                              "distance; mugs 0.027-0.029, bottles 0.010, boxes and wedges 0.056+)")
    spin_spread_iou: float = cfg_field(0.005, "quality.spin_spread_deg counts the turns whose shifted silhouette IoU "
                                              "lies within this of the pose's: the outline cannot tell them apart")
    wide_search: int = cfg_field(4, "where the refined pose fits the crop poorly (relit score above wide_relit or "
                                    "silhouette IoU below wide_iou), refine this many retrieval matches that lie in "
                                    "other basins (wide_min_turn_deg apart and from the hypotheses), rank them as "
                                    "the hypotheses, and keep the winner where its refined loss is lower and its relit "
                                    "score lower by wide_relit_margin (0: off; default-profile EPYC records, refined "
                                    "ADD(S) ablation / held-out: off 85.8 / 82.5 %, 4 87.5 / 82.5 %, on 17 % and 24 % "
                                    "of the frames, about 3 s more on those)")
    wide_pool: int = cfg_field(48, "retrieval matches (template, in-plane angle) the wide search's candidates are "
                                   "drawn from, best first")
    wide_min_turn_deg: float = cfg_field(25.0, "least rotation between two wide-search candidates and from the "
                                               "refined pose and the initial hypotheses")
    wide_relit: float = cfg_field(0.4, "the wide search runs where the refined pose's relit score is above this ... "
                                       "(0.3 with wide_iou 0.9, 8 candidates, wide_relit_weight 1: on 27 % and 42 % of "
                                       "the frames, 86.7 / 82.5 %, held-out init + refine 3.49 s median)")
    wide_iou: float = cfg_field(0.85, "... or its silhouette IoU with the query mask below this")
    wide_relit_weight: float = cfg_field(2.0, "the wide search's candidates are ranked as the hypotheses are, with this "
                                              "in place of hypothesis_relit_weight: the search runs where the shading "
                                              "disagrees (ablation objects: 1: 86.7 %, 2: 87.5 %; held-out 82.5 % at 2, as at 1 "
                                              "with the looser gate)")
    wide_relit_margin: float = cfg_field(0.1, "a wide-search pose is kept only where its relit score is lower than the "
                                              "refined pose's by at least this (and its refined loss lower)")
    query: LearnedSegmenterConfig = cfg_field(LearnedSegmenterConfig(), "the learned query segmenter: thresholds, "
                                              "localisation scales, GrabCut, prior_weight (query_segmenter learned)")

    def check(self) -> None:
        """Raise :class:`ConfigError` for values that cannot work."""
        if self.working_size < 16 or self.margin < 0:
            raise ConfigError(f"pipeline: need working_size >= 16 and margin >= 0, got {self.working_size} and "
                              f"{self.margin}")
        if self.hypothesis_relit_weight < 0:
            raise ConfigError(f"pipeline: hypothesis_relit_weight must be >= 0, got {self.hypothesis_relit_weight}")
        if not 0.0 <= self.hypothesis_agreement <= 1.0:
            raise ConfigError(f"pipeline: hypothesis_agreement must be in [0, 1], got {self.hypothesis_agreement}")
        if self.hypothesis_stage not in HYPOTHESIS_STAGES:
            raise ConfigError(f"pipeline: hypothesis_stage must be one of {', '.join(HYPOTHESIS_STAGES)}, "
                              f"got {self.hypothesis_stage!r}")
        if not 0.0 <= self.init_mask_agreement <= 1.0 or self.init_mask_band < 1:
            raise ConfigError(f"pipeline: need 0 <= init_mask_agreement <= 1 and init_mask_band >= 1, got "
                              f"{self.init_mask_agreement} and {self.init_mask_band}")
        if self.init_mask_mode not in INIT_MASK_MODES:
            raise ConfigError(f"pipeline: init_mask_mode must be one of {', '.join(INIT_MASK_MODES)}, "
                              f"got {self.init_mask_mode!r}")
        if self.mask_rounds < 0:
            raise ConfigError(f"pipeline: mask_rounds must be >= 0, got {self.mask_rounds}")
        spin = {f.name: getattr(self, f.name) for f in fields(self) if f.name.startswith("spin_")}
        bad = {k: v for k, v in spin.items() if v < 0}
        if bad or self.spin_step_deg >= 180:
            raise ConfigError(f"pipeline: need 0 <= spin_step_deg < 180 and every spin_* setting >= 0, got "
                              f"{', '.join(f'{k}={v}' for k, v in (bad or {'spin_step_deg': self.spin_step_deg}).items())}")
        if min(self.flip_check, self.flip_margin, self.flip_tolerance, self.hypothesis_tolerance) < 0:
            raise ConfigError(f"pipeline: flip_check, flip_margin, flip_tolerance and hypothesis_tolerance must be "
                              f">= 0, got {self.flip_check}, {self.flip_margin}, {self.flip_tolerance} and "
                              f"{self.hypothesis_tolerance}")
        if min(self.wide_search, self.wide_pool, self.wide_min_turn_deg, self.wide_relit_margin, self.wide_relit_weight) < 0:
            raise ConfigError(f"pipeline: wide_search, wide_pool, wide_min_turn_deg, wide_relit_margin and "
                              f"wide_relit_weight must be >= 0, got {self.wide_search}, {self.wide_pool}, "
                              f"{self.wide_min_turn_deg}, {self.wide_relit_margin} and {self.wide_relit_weight}")
        self.query.check()


@register("pipeline", "default", config=PipelineConfig)
class PipelineSettings:
    """The pose pipeline's own settings (working crop, query masks, hypothesis choice, mask rounds, flip check,
    spin and wide search)."""

    def __init__(self, cfg: PipelineConfig | None = None) -> None:
        self.cfg = cfg or PipelineConfig()
        self.cfg.check()
