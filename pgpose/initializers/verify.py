"""Scoring pose hypotheses by how well the object's render covers the query mask.

Two initialisers can disagree (PnP on learned correspondences, template retrieval); the pose
whose rendered silhouette overlaps the query's mask best is the likelier one. Rendering the
Gaussians' alpha at a small size costs a few milliseconds per hypothesis.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import torch

from pgpose.errors import PgposeError
from pgpose.render.fixed import FixedGaussians, fit_longer_side
from pgpose.segmenters.grabcut import mask_iou


class SilhouetteScorer:
    """Silhouette IoU of the object's Gaussians rendered at a pose against a query mask.

    Args:
        size: longer side (px) the crop is scored at.
        min_opacity: Gaussians with lower opacity are not rendered.
        backend: rasterizer backend.
    """

    def __init__(self, size: int = 64, min_opacity: float = 0.02, backend: str = "auto") -> None:
        self.size = int(size)
        self.min_opacity = float(min_opacity)
        self.backend = backend
        self._g: FixedGaussians | None = None

    def attach(self, gaussians: Any) -> None:
        """Keep the (opaque enough) Gaussians of a :class:`GaussianModel`."""
        self._g = FixedGaussians(gaussians, self.min_opacity)

    def iou(self, T_cam_obj: np.ndarray, K: np.ndarray, mask: np.ndarray) -> float:
        """IoU of the rendered silhouette (alpha > 0.5) and ``mask``.

        Args:
            T_cam_obj: (4, 4) pose hypothesis.
            K: (3, 3) intrinsics of the crop.
            mask: (H, W) bool query mask.

        Returns:
            IoU in [0, 1] (0 when both are empty or the object is behind the camera).
        """
        if self._g is None:
            raise PgposeError("SilhouetteScorer: call attach(gaussians) first")
        T = np.asarray(T_cam_obj, np.float64)
        if T[2, 3] <= 0:
            return 0.0
        Ks, (sw, sh) = fit_longer_side(K, *mask.shape, self.size)
        with torch.no_grad():
            out = self._g.render(torch.as_tensor(Ks, dtype=torch.float32), torch.as_tensor(T, dtype=torch.float32),
                                 (sw, sh), self.backend)
        rendered = out["alpha"].numpy() > 0.5
        small = cv2.resize(mask.astype(np.float32), (sw, sh), interpolation=cv2.INTER_AREA) > 0.5
        return mask_iou(rendered, small)
