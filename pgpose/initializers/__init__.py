"""Initial pose from a query crop (kind ``initializer``): ``pnp`` and ``retrieval``."""

from pgpose.initializers.base import InitResult
from pgpose.initializers.pnp import PnPConfig, PnPInitializer
from pgpose.initializers.retrieval import RetrievalConfig, RetrievalInitializer
from pgpose.initializers.solve import PnPSolution, solve_pnp

__all__ = ["InitResult", "PnPConfig", "PnPInitializer", "PnPSolution", "RetrievalConfig", "RetrievalInitializer", "solve_pnp"]
