"""Settings of the pose pipeline (variant slot ``pipeline``), so ``--set pipeline.KEY=VALUE`` tunes them.

The pipeline itself is not interchangeable; what it does between the components (how it crops,
how it segments a query without a given mask, how it chooses among refined hypotheses, the mask
rounds and the flip check) is configured here, and the settings travel with the resolved variant
(``variant.json`` next to every result), e.g.
``pgpose eval --data D --set pipeline.mask_rounds=0 --set pipeline.query.prior_weight=0``.
"""

from __future__ import annotations

from dataclasses import dataclass

from pgpose.config import cfg_field
from pgpose.correspondences.learned.segmenter import LearnedSegmenterConfig
from pgpose.errors import ConfigError
from pgpose.registry import register

#: When the pipeline ranks refined hypotheses (``PipelineConfig.hypothesis_stage``).
HYPOTHESIS_STAGES = ("fine", "coarse")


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
    flip_check: float = cfg_field(0.3, "relit score (the share of the crop's appearance the render cannot explain "
                                       "under any directional light) above which a refined pose is compared with its "
                                       "near-symmetric turns (1 or more: never)")
    flip_margin: float = cfg_field(0.15, "a turn is refined, and kept, only where its relit score is lower by this")
    flip_tolerance: float = cfg_field(0.3, "a kept turn's refined loss may exceed the pose's by at most this fraction")
    query: LearnedSegmenterConfig = cfg_field(LearnedSegmenterConfig(), "the learned query segmenter: thresholds, "
                                              "localisation scales, GrabCut, prior_weight (query_segmenter learned)")

    def check(self) -> None:
        """Raise :class:`ConfigError` for values that cannot work."""
        if self.working_size < 16 or self.margin < 0:
            raise ConfigError(f"pipeline: need working_size >= 16 and margin >= 0, got {self.working_size} and "
                              f"{self.margin}")
        if not 0.0 <= self.hypothesis_agreement <= 1.0:
            raise ConfigError(f"pipeline: hypothesis_agreement must be in [0, 1], got {self.hypothesis_agreement}")
        if self.hypothesis_stage not in HYPOTHESIS_STAGES:
            raise ConfigError(f"pipeline: hypothesis_stage must be one of {', '.join(HYPOTHESIS_STAGES)}, "
                              f"got {self.hypothesis_stage!r}")
        if self.mask_rounds < 0:
            raise ConfigError(f"pipeline: mask_rounds must be >= 0, got {self.mask_rounds}")
        if min(self.flip_check, self.flip_margin, self.flip_tolerance, self.hypothesis_tolerance) < 0:
            raise ConfigError(f"pipeline: flip_check, flip_margin, flip_tolerance and hypothesis_tolerance must be "
                              f">= 0, got {self.flip_check}, {self.flip_margin}, {self.flip_tolerance} and "
                              f"{self.hypothesis_tolerance}")
        self.query.check()


@register("pipeline", "default", config=PipelineConfig)
class PipelineSettings:
    """The pose pipeline's own settings (working crop, query masks, hypothesis choice, mask rounds, flip check)."""

    def __init__(self, cfg: PipelineConfig | None = None) -> None:
        self.cfg = cfg or PipelineConfig()
        self.cfg.check()
