"""AKAZE keypoints and binary M-LDB descriptors (OpenCV).

OpenCV 5 moved AKAZE to the contrib module ``cv2.xfeatures2d``; OpenCV 4 has it as
``cv2.AKAZE_create``. Both are supported.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pgpose.config import cfg_field
from pgpose.errors import ConfigError
from pgpose.features.base import FeatureExtractor, Keypoints, from_opencv, opencv_mask, to_gray
from pgpose.registry import register

#: Width in bytes of the full-size 3-channel M-LDB descriptor (486 bits).
MLDB_BYTES = 61


def _akaze_namespace():
    """The OpenCV namespace holding ``AKAZE_create`` and the ``AKAZE_DESCRIPTOR_*`` constants.

    Raises:
        ConfigError: this OpenCV build has no AKAZE (install opencv-contrib-python-headless).
    """
    xf = getattr(cv2, "xfeatures2d", None)
    if xf is not None and hasattr(xf, "AKAZE_create"):
        return xf
    if hasattr(cv2, "AKAZE_create"):
        return cv2
    raise ConfigError(
        f"feature 'akaze': OpenCV {cv2.__version__} has neither cv2.xfeatures2d.AKAZE_create nor "
        "cv2.AKAZE_create; install opencv-contrib-python-headless"
    )


@dataclass
class AkazeConfig:
    """Configuration of the ``akaze`` feature extractor."""

    max_keypoints: int = cfg_field(2048, "keep at most this many keypoints, strongest first (0: no limit)")
    threshold: float = cfg_field(0.001, "detector response threshold (lower: more keypoints)")
    n_octaves: int = cfg_field(4, "number of octaves of the nonlinear scale space")
    n_octave_layers: int = cfg_field(4, "sub-levels per octave")
    upright: bool = cfg_field(False, "skip orientation estimation (faster, not rotation invariant)")


@register("feature", "akaze", config=AkazeConfig)
class AkazeExtractor(FeatureExtractor):
    """AKAZE (Alcantarilla et al. 2013) keypoints with 61-byte binary M-LDB descriptors."""

    name = "akaze"
    binary = True
    descriptor_dim = MLDB_BYTES

    def __init__(self, cfg: AkazeConfig | None = None) -> None:
        self.cfg = cfg or AkazeConfig()
        self.max_keypoints = self.cfg.max_keypoints
        ns = _akaze_namespace()
        desc_type = ns.AKAZE_DESCRIPTOR_MLDB_UPRIGHT if self.cfg.upright else ns.AKAZE_DESCRIPTOR_MLDB
        self._akaze = ns.AKAZE_create(
            descriptor_type=desc_type,
            threshold=self.cfg.threshold,
            nOctaves=self.cfg.n_octaves,
            nOctaveLayers=self.cfg.n_octave_layers,
        )

    def _detect(self, image: np.ndarray, mask: np.ndarray | None) -> Keypoints:
        kps, desc = self._akaze.detectAndCompute(to_gray(image), opencv_mask(mask))
        return from_opencv(kps, desc, self.descriptor_dim, binary=True)
