"""Keypoint/descriptor extractors (kind ``feature``) and descriptor matching.

Importing this package registers the built-in extractors: ``sift``, ``orb``, ``akaze`` (OpenCV)
and ``superpoint`` (a local weights file is required to build it).
"""

from pgpose.features import akaze, orb, sift, superpoint
from pgpose.features.base import FeatureExtractor, Keypoints
from pgpose.features.matching import knn_descriptors, match_descriptors

__all__ = [
    "FeatureExtractor",
    "Keypoints",
    "akaze",
    "knn_descriptors",
    "match_descriptors",
    "orb",
    "sift",
    "superpoint",
]
