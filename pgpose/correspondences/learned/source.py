"""The ``learned`` correspondence source: per-pixel object coordinates from the record's CorrNet."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from pgpose.config import cfg_field
from pgpose.correspondences.base import Correspondences
from pgpose.correspondences.learned.model import CorrNetModel
from pgpose.errors import PgposeError, ShapeError
from pgpose.registry import register


@dataclass
class LearnedCorrespondenceConfig:
    """Dense 2D-3D correspondences predicted by the object's CorrNet."""

    threshold: float = cfg_field(0.5, "object probability above which a pixel gives a correspondence")
    max_points: int = cfg_field(600, "most correspondences returned (the most confident, evenly subsampled)")
    keep_fraction: float = cfg_field(0.8, "share of object pixels kept, ranked by predicted confidence")
    erode: int = cfg_field(1, "output pixels eroded off the predicted mask's border (unreliable coordinates)")


@register("correspondence", "learned", config=LearnedCorrespondenceConfig)
class LearnedCorrespondences:
    """Regresses object coordinates for every pixel of the query crop (trained at build time)."""

    def __init__(self, cfg: LearnedCorrespondenceConfig | None = None) -> None:
        self.cfg = cfg or LearnedCorrespondenceConfig()
        self.model: CorrNetModel | None = None

    def attach(self, record: Any) -> None:
        """Load the record's ``corrnet.pt``.

        Raises:
            RecordError: the record was built without the correspondence network.
        """
        self.model = CorrNetModel.from_record(record)

    def correspond(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> Correspondences:
        """Correspondences of one query crop.

        Args:
            image: (H, W, 3) uint8 RGB crop around the object.
            K: (3, 3) intrinsics of the crop (unused: correspondences are in its pixels).
            mask: (H, W) bool object mask of the crop, intersected with the predicted one.

        Returns:
            ``pts2d`` (M, 2) in the input image's pixels (continuous convention), ``pts3d``
            (M, 3) object-frame metres, ``weights`` (M,) in (0, 1]; ``info`` has the predicted
            object pixel count, the mean object probability and ``grid_px``, the side of one
            network output pixel in input pixels (a PnP-RANSAC threshold of ~3 ``grid_px``
            suits these dense, slightly noisy correspondences).

        Raises:
            PgposeError: :meth:`attach` was not called.
            ShapeError: malformed image, K or mask.
        """
        if self.model is None:
            raise PgposeError("learned correspondences: call attach(record) before correspond()")
        if np.asarray(K).shape != (3, 3):
            raise ShapeError(f"learned correspondences: expected K of shape (3, 3), got {np.asarray(K).shape}")
        pred = self.model.predict(image)
        keep = pred.prob > self.cfg.threshold
        if self.cfg.erode > 0:
            k = 2 * self.cfg.erode + 1
            keep = cv2.erode(keep.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
        if mask is not None:
            mask = np.asarray(mask, bool)
            if mask.shape != image.shape[:2]:
                raise ShapeError(f"learned correspondences: mask shape {mask.shape} != image shape {image.shape[:2]}")
            gh, gw = keep.shape
            small = cv2.resize(mask.astype(np.uint8), (gw, gh), interpolation=cv2.INTER_NEAREST).astype(bool)
            keep &= small
        n_obj = int(keep.sum())
        grid_px = float(max(image.shape[1] / keep.shape[1], image.shape[0] / keep.shape[0]))
        if n_obj == 0:
            return Correspondences.empty(object_pixels=0, mean_prob=float(pred.prob.mean()), grid_px=grid_px)
        ii, jj = np.nonzero(keep)
        ls = pred.log_scale[ii, jj]
        order = np.argsort(ls, kind="stable")[: max(1, int(round(self.cfg.keep_fraction * n_obj)))]
        order = np.sort(order)  # back to raster order, then an even stride over the kept pixels
        if len(order) > self.cfg.max_points:
            order = order[np.linspace(0, len(order) - 1, self.cfg.max_points).round().astype(int)]
        ii, jj = ii[order], jj[order]
        w = np.exp(-np.clip(ls[order] - ls[order].min(), 0, 20))
        return Correspondences(pred.uv[ii, jj].astype(np.float64), pred.coords[ii, jj], w.astype(np.float64),
                               {"object_pixels": n_obj, "mean_prob": float(pred.prob[keep].mean()), "grid_px": grid_px})
