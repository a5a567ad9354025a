"""Learned correspondences: a per-object coordinate-regression network trained at build time.

The ``corrnet`` build stage renders the record's Gaussians from many poses, composites them over
random backgrounds with occluders and random relighting, and trains a small U-Net (CorrNet) to
predict per-pixel object coordinates and a mask. Online, the ``learned`` correspondence source
turns its predictions into 2D-3D pairs for PnP, and :class:`LearnedSegmenter` uses the mask head
to segment query crops and localise the object in full frames.
"""

from pgpose.correspondences.learned import stage  # noqa: F401  (registers the build stage)
from pgpose.correspondences.learned.config import CorrNetConfig
from pgpose.correspondences.learned.model import CorrNetModel, Prediction
from pgpose.correspondences.learned.network import CorrNet
from pgpose.correspondences.learned.segmenter import LearnedSegmenter, LearnedSegmenterConfig
from pgpose.correspondences.learned.source import LearnedCorrespondenceConfig, LearnedCorrespondences
from pgpose.correspondences.learned.train import train_corrnet

__all__ = [
    "CorrNet",
    "CorrNetConfig",
    "CorrNetModel",
    "LearnedCorrespondenceConfig",
    "LearnedCorrespondences",
    "LearnedSegmenter",
    "LearnedSegmenterConfig",
    "Prediction",
    "train_corrnet",
]
