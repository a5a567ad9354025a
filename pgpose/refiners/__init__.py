"""Pose refinement (kind ``refiner``): ``gs`` (render-and-compare on the pose) and ``none``."""

from pgpose.refiners.base import RefineResult
from pgpose.refiners.gs import GSRefiner, GSRefinerConfig
from pgpose.refiners.none import NoRefiner

__all__ = ["GSRefiner", "GSRefinerConfig", "NoRefiner", "RefineResult"]
