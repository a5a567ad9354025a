"""2D-3D correspondences between a query crop and the object: the input of PnP.

A correspondence source (registry kind ``correspondence``) turns a query crop into pairs of
pixel coordinates and object-frame 3D points. Classical sources match keypoint descriptors
against templates rendered from the object record; the learned source regresses object
coordinates per pixel with a network trained at build time. The ``pnp`` initialiser takes any of
them by name (``--set initializer.features=sift``).

Life cycle: ``src = registry.build("correspondence", name, cfg)``, then
``src.attach(record)`` once per object (loads or computes what the source needs from the
record, caching derived data in the record's artifact area), then ``src.correspond(...)`` per
query.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass
class Correspondences:
    """Pairs of 2D query pixels and 3D object points.

    Attributes:
        pts2d: (M, 2) float64 pixel coordinates in the query crop; continuous convention, the
            centre of pixel (row i, column j) is (j + 0.5, i + 0.5).
        pts3d: (M, 3) float64 object-frame points in metres.
        weights: (M,) float64 confidences in [0, 1] (1 when the source has none).
        info: source-specific numbers worth reporting (keypoint counts, matches, ...).
    """

    pts2d: np.ndarray
    pts3d: np.ndarray
    weights: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.pts2d.shape[0])

    @staticmethod
    def empty(**info: Any) -> Correspondences:
        """No correspondences."""
        return Correspondences(np.zeros((0, 2)), np.zeros((0, 3)), np.zeros(0), dict(info))


class CorrespondenceSource(Protocol):
    """What the ``pnp`` initialiser needs from a correspondence source."""

    def attach(self, record: Any) -> None:
        """Prepare for one object record (load or build templates, weights, ...)."""

    def correspond(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> Correspondences:
        """Correspondences of one query crop.

        Args:
            image: (H, W, 3) uint8 RGB query crop.
            K: (3, 3) intrinsics of the crop.
            mask: (H, W) bool object mask of the crop, when known.
        """
