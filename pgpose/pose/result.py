"""The result of :meth:`pgpose.pose.PosePipeline.estimate`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class PoseResult:
    """A pose estimate for one image.

    Attributes:
        T_cam_obj: (4, 4) float64 object-to-camera pose in the camera of the *given* image
            (metres), or None when no pose could be estimated.
        T_init: (4, 4) initial pose (before refinement), or None.
        status: ``"ok"`` or the reason the estimate failed or degraded.
        initializer: what the initialiser reported (name, inliers, reproj error, fallback).
        refiner: what the refiner reported (final loss, iterations).
        timings: seconds per stage: ``segmentation``, ``crop``, ``init``, ``refine``, ``total``.
        bbox: ``(x0, y0, x1, y1)`` of the square working crop in the given image, or None.
        notes: extra messages (which segmenter was used, fallbacks).
        quality: how well the pose explains the query: ``silhouette_iou``, the IoU of the
            silhouette rendered at the pose with the object mask it was refined against (absent
            without a mask or a pose); ``relit`` (with a mask, as the IoU), the share of
            the crop's appearance the render cannot explain under any directional light;
            ``spin_spread_deg``, for an object with a spin axis (a mug), the largest turn about
            it whose outline fits the mask as well as the pose's, scored by the spin search
            before the mask round (0: the outline fixes the turn; 45-180: a hidden handle, the
            turn is the correspondences' guess).
    """

    T_cam_obj: np.ndarray | None
    T_init: np.ndarray | None
    status: str
    initializer: dict[str, Any] = field(default_factory=dict)
    refiner: dict[str, Any] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    bbox: tuple[float, float, float, float] | None = None
    notes: list[str] = field(default_factory=list)
    quality: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether a pose was estimated."""
        return self.T_cam_obj is not None

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (poses as nested lists)."""
        def mat(T: np.ndarray | None) -> list | None:
            return None if T is None else np.asarray(T, dtype=np.float64).round(8).tolist()

        return {
            "T_cam_obj": mat(self.T_cam_obj),
            "T_init": mat(self.T_init),
            "status": self.status,
            "initializer": dict(self.initializer),
            "refiner": dict(self.refiner),
            "timings": {k: round(float(v), 4) for k, v in self.timings.items()},
            "bbox": None if self.bbox is None else [round(float(v), 2) for v in self.bbox],
            "notes": list(self.notes),
            "quality": {k: round(float(v), 4) for k, v in self.quality.items()},
        }
