"""The online stage: query localisation, cropping, the pose pipeline, results and overlays."""

from pgpose.pose.crop import Crop, cut, make_crop, mask_bbox, square_window
from pgpose.pose.overlay import draw_pose, write_overlay
from pgpose.pose.pipeline import PosePipeline
from pgpose.pose.query import QUERY_SEGMENTERS, Localisation, QueryLocator
from pgpose.pose.result import PoseResult

__all__ = [
    "QUERY_SEGMENTERS",
    "Crop",
    "Localisation",
    "PosePipeline",
    "PoseResult",
    "QueryLocator",
    "cut",
    "draw_pose",
    "make_crop",
    "mask_bbox",
    "square_window",
    "write_overlay",
]
