"""The common result of pose initialisers (registry kind ``initializer``) and their checks.

Life cycle: ``init = registry.build("initializer", name, cfg)``, ``init.attach(record)`` once per
object, then ``init.initialize(crop, K, mask)`` per query crop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pgpose.errors import ShapeError
from pgpose.features.base import check_image, check_mask


@dataclass
class InitResult:
    """An initial pose and how it was obtained.

    Attributes:
        T_cam_obj: (4, 4) float64 object-to-camera pose in the crop's camera (metres), or None
            when no pose could be found (then ``status`` says why).
        name: the initialiser that produced the pose (``pnp`` or ``retrieval``).
        inliers: RANSAC inliers (0 for retrieval).
        reproj_error_px: mean reprojection error of the inliers in pixels (NaN for retrieval).
        fallback: why ``pnp`` fell back to retrieval, or None.
        score: the initialiser's confidence (inlier ratio for PnP, similarity for retrieval).
        seconds: wall time of the call.
        status: ``"ok"`` or the reason no pose was found.
        info: extra numbers (correspondence counts, template index, in-plane angle, ...);
            ``hypotheses``, the ranked hypotheses with their agreement and pose, is also in
            :meth:`summary`.
        matches: ``((M, 2) crop pixels, (M, 3) object points)`` of the PnP inliers, for refiners
            that keep the pose consistent with them; None for retrieval.
        alternatives: other hypotheses the initialiser considered and ranked lower; the pipeline
            refines them too and keeps the best (see ``PosePipeline.hypothesis_tolerance``).
        correspondences: ``((M, 2) crop pixels, (M, 3) object points, (M,) weights)``, every
            2D-3D correspondence the hypotheses were ranked by, so refined poses can be scored
            the same way; None when there were none.
    """

    T_cam_obj: np.ndarray | None
    name: str
    inliers: int = 0
    reproj_error_px: float = float("nan")
    fallback: str | None = None
    score: float = 0.0
    seconds: float = 0.0
    status: str = "ok"
    info: dict[str, Any] = field(default_factory=dict)
    matches: tuple[np.ndarray, np.ndarray] | None = None
    alternatives: list[InitResult] = field(default_factory=list)
    correspondences: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def summary(self) -> dict[str, Any]:
        """JSON-friendly dict (the pose excluded; NaN becomes None)."""
        err = None if not np.isfinite(self.reproj_error_px) else round(float(self.reproj_error_px), 3)
        return {
            "name": self.name,
            "inliers": int(self.inliers),
            "reproj_error_px": err,
            "fallback": self.fallback,
            "score": round(float(self.score), 4),
            "seconds": round(float(self.seconds), 4),
            "status": self.status,
            **({"hypotheses": self.info["hypotheses"]} if "hypotheses" in self.info else {}),
        }


def check_query(image: np.ndarray, K: np.ndarray, mask: np.ndarray | None, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Validate a query crop, its intrinsics and optional mask.

    Returns:
        ``(image (H, W, 3) uint8, K (3, 3) float64, mask (H, W) bool or None)``.

    Raises:
        ShapeError: wrong shapes or dtypes.
    """
    image = check_image(image, where)
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ShapeError(f"{where}: K must be (3, 3), got {K.shape}")
    return image, K, check_mask(mask, image.shape[:2], where)
