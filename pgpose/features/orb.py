"""ORB keypoints and 256-bit binary descriptors (OpenCV)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pgpose.config import cfg_field
from pgpose.errors import ConfigError
from pgpose.features.base import FeatureExtractor, Keypoints, from_opencv, opencv_mask, to_gray
from pgpose.registry import register


@dataclass
class OrbConfig:
    """Configuration of the ``orb`` feature extractor."""

    max_keypoints: int = cfg_field(2000, "keep at most this many keypoints, strongest first (>= 1)")
    scale_factor: float = cfg_field(1.2, "ratio between consecutive pyramid levels (> 1)")
    n_levels: int = cfg_field(8, "number of pyramid levels")
    edge_threshold: int = cfg_field(
        31, "border in pixels where no keypoint is detected (about the patch size)"
    )
    patch_size: int = cfg_field(31, "size of the patch the BRIEF descriptor samples")
    fast_threshold: int = cfg_field(20, "FAST corner intensity threshold (lower: more keypoints)")


@register("feature", "orb", config=OrbConfig)
class OrbExtractor(FeatureExtractor):
    """ORB (Rublee et al. 2011) keypoints with 32-byte binary descriptors, via OpenCV."""

    name = "orb"
    binary = True
    descriptor_dim = 32

    def __init__(self, cfg: OrbConfig | None = None) -> None:
        self.cfg = cfg or OrbConfig()
        if self.cfg.max_keypoints < 1:
            raise ConfigError(f"feature 'orb': max_keypoints must be >= 1, got {self.cfg.max_keypoints}")
        self.max_keypoints = self.cfg.max_keypoints
        self._orb = cv2.ORB_create(
            nfeatures=max(self.cfg.max_keypoints, 1),
            scaleFactor=self.cfg.scale_factor,
            nlevels=self.cfg.n_levels,
            edgeThreshold=self.cfg.edge_threshold,
            patchSize=self.cfg.patch_size,
            fastThreshold=self.cfg.fast_threshold,
        )

    def _detect(self, image: np.ndarray, mask: np.ndarray | None) -> Keypoints:
        kps, desc = self._orb.detectAndCompute(to_gray(image), opencv_mask(mask))
        return from_opencv(kps, desc, self.descriptor_dim, binary=True)
