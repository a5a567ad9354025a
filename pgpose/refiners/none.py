"""The ``none`` refiner: the initial pose is the answer (the ``no-refiner`` ablation)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pgpose.refiners.base import RefineResult
from pgpose.registry import register


@register("refiner", "none")
class NoRefiner:
    """Returns the initial pose unchanged."""

    name = "none"

    def attach(self, record: Any) -> None:
        """Nothing to prepare."""

    def refine(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None, T_init: np.ndarray,
               matches: tuple[np.ndarray, np.ndarray] | None = None) -> RefineResult:
        """The initial pose.

        Args:
            image: (H, W, 3) uint8 crop (unused).
            K: (3, 3) intrinsics (unused).
            mask: (H, W) bool mask or None (unused).
            T_init: (4, 4) initial pose.
            matches: the initialiser's inlier correspondences (unused).

        Returns:
            ``T_init`` (a float64 copy), zero iterations.
        """
        return RefineResult(np.array(T_init, dtype=np.float64), self.name, status="ok")
