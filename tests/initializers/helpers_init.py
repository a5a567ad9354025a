"""Shared helpers of the initialiser tests: pose errors and a query view of the toy record."""

from __future__ import annotations

import numpy as np

from pgpose.pose.toy import render_view
from pgpose.templates import load_templates, look_at


def rot_err_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def query_view(record, template: int, inplane_deg: float, size: int = 96, offset=(0.004, -0.003, 0.02)):
    """A view near a template's viewpoint, turned in plane and off-centre: (image, mask, K, T_gt)."""
    tpl = load_templates(record)
    T = tpl.T_cam_obj[template].copy()
    a = np.radians(inplane_deg)
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    T[:3, :3] = Rz @ T[:3, :3]
    T[:3, 3] = Rz @ T[:3, 3] + np.asarray(offset)
    f = tpl.K[template][0, 0] * size / tpl.size
    K = np.array([[f, 0, size / 2 + 3.0], [0, f, size / 2 - 2.0], [0, 0, 1]])
    img, mask = render_view(record.gaussians, K, T, size, size)
    return img, mask, K, T


__all__ = ["look_at", "query_view", "rot_err_deg"]
