"""Segmenters (kind ``segmenter``): how an object mask is obtained for a frame.

Importing this package registers the built-ins: ``dataset`` (stored masks) and ``box-grabcut``
(GrabCut seeded by the projected 3D box, made consistent across views by voxel carving).
"""

from pgpose.segmenters import box_grabcut, dataset
from pgpose.segmenters.base import Segmenter
from pgpose.segmenters.box_grabcut import BoxGrabCutConfig, BoxGrabCutSegmenter
from pgpose.segmenters.carving import VoxelHull, carve_visual_hull, hull_silhouette
from pgpose.segmenters.dataset import DatasetSegmenter

__all__ = [
    "BoxGrabCutConfig",
    "BoxGrabCutSegmenter",
    "DatasetSegmenter",
    "Segmenter",
    "VoxelHull",
    "box_grabcut",
    "carve_visual_hull",
    "dataset",
    "hull_silhouette",
]
