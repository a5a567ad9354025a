"""SIFT keypoints and 128-D float descriptors (OpenCV)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pgpose.config import cfg_field
from pgpose.features.base import FeatureExtractor, Keypoints, from_opencv, opencv_mask, to_gray
from pgpose.registry import register


@dataclass
class SiftConfig:
    """Configuration of the ``sift`` feature extractor."""

    max_keypoints: int = cfg_field(2048, "keep at most this many keypoints, strongest first (0: no limit)")
    n_octave_layers: int = cfg_field(3, "scale levels per octave of the difference-of-Gaussians pyramid")
    contrast_threshold: float = cfg_field(
        0.04, "reject low-contrast extrema below this DoG response (lower: more keypoints)"
    )
    edge_threshold: float = cfg_field(
        10.0, "reject edge-like extrema with a principal curvature ratio above this"
    )
    sigma: float = cfg_field(1.6, "Gaussian blur of the first octave, in pixels")
    precise_upscale: bool = cfg_field(
        True,
        "upsample the first octave with exact pixel-centre alignment (off: OpenCV's legacy +0.25 px bias)",
    )


@register("feature", "sift", config=SiftConfig)
class SiftExtractor(FeatureExtractor):
    """SIFT (Lowe 2004) keypoints with 128-D float32 descriptors, via OpenCV."""

    name = "sift"
    binary = False
    descriptor_dim = 128

    def __init__(self, cfg: SiftConfig | None = None) -> None:
        self.cfg = cfg or SiftConfig()
        self.max_keypoints = self.cfg.max_keypoints
        self._sift = cv2.SIFT_create(
            nfeatures=0,
            nOctaveLayers=self.cfg.n_octave_layers,
            contrastThreshold=self.cfg.contrast_threshold,
            edgeThreshold=self.cfg.edge_threshold,
            sigma=self.cfg.sigma,
            enable_precise_upscale=self.cfg.precise_upscale,
        )

    def _detect(self, image: np.ndarray, mask: np.ndarray | None) -> Keypoints:
        kps, desc = self._sift.detectAndCompute(to_gray(image), opencv_mask(mask))
        return from_opencv(kps, desc, self.descriptor_dim, binary=False)
