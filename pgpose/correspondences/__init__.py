"""2D-3D correspondence sources for PnP initialisation (kind ``correspondence``)."""

from pgpose.correspondences import (
    classical,  # noqa: F401
    learned,  # noqa: F401
)
from pgpose.correspondences.base import Correspondences, CorrespondenceSource

__all__ = ["Correspondences", "CorrespondenceSource"]
