"""Differentiable geometry: SO(3)/SE(3) maps, quaternions, pinhole projection (OpenCV pixels); a rigid fit."""

from pgpose.geometry.camera import (
    PIXEL_CENTER,
    backproject_depth,
    image_zoom,
    pixel_grid,
    pixel_rays,
    project_points,
)
from pgpose.geometry.quaternion import quat_to_rotmat, rotmat_to_quat
from pgpose.geometry.rigid import rigid_fit
from pgpose.geometry.se3 import invert_pose, perturb_pose, se3_exp, se3_log, transform_points
from pgpose.geometry.so3 import skew, so3_exp, so3_log

__all__ = [
    "PIXEL_CENTER",
    "backproject_depth",
    "image_zoom",
    "invert_pose",
    "perturb_pose",
    "pixel_grid",
    "pixel_rays",
    "project_points",
    "quat_to_rotmat",
    "rigid_fit",
    "rotmat_to_quat",
    "se3_exp",
    "se3_log",
    "skew",
    "so3_exp",
    "so3_log",
    "transform_points",
]
