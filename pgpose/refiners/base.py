"""The common result of pose refiners (registry kind ``refiner``).

Life cycle: ``ref = registry.build("refiner", name, cfg)``, ``ref.attach(record)`` once per
object, then ``ref.refine(crop, K, mask, T_init)`` per query crop. Refiners that accept a ``matches``
keyword (``((M, 2) pixels, (M, 3) object points)``) also get the initialiser's PnP inliers
(see :func:`accepts_matches`).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class RefineResult:
    """A refined pose and how the refinement went.

    Attributes:
        T_cam_obj: (4, 4) float64 refined object-to-camera pose (metres).
        name: the refiner (``gs`` or ``none``).
        loss: final loss at the finest resolution (NaN when nothing was optimised).
        initial_loss: loss of the initial pose at the finest resolution (NaN likewise; at the
            coarse stages' finest where the pipeline ranked hypotheses there).
        iterations: optimisation steps taken over all resolutions.
        seconds: wall time.
        status: ``"ok"`` or why the pose was returned unchanged.
        info: per-term losses and per-stage iteration counts; when the pipeline refined several
            hypotheses, ``from`` (the winner's initial hypothesis) and ``hypotheses`` (each one's
            loss and edge agreement), and ``mask_rounds`` (whether each re-segmentation with the
            refined silhouette changed the mask), which :meth:`summary` reports too.
    """

    T_cam_obj: np.ndarray
    name: str
    loss: float = float("nan")
    initial_loss: float = float("nan")
    iterations: int = 0
    seconds: float = 0.0
    status: str = "ok"
    info: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-friendly dict (the pose excluded; NaN becomes None)."""
        def num(x: float) -> float | None:
            return None if not np.isfinite(x) else round(float(x), 6)

        out = {"name": self.name, "final_loss": num(self.loss), "initial_loss": num(self.initial_loss),
               "iterations": int(self.iterations), "seconds": round(float(self.seconds), 4), "status": self.status}
        for key in ("from", "hypotheses", "mask_rounds", "spin", "flip_check", "wide_search"):  # set by PosePipeline
            if key in self.info:
                out[key] = self.info[key]
        return out


def accepts_keyword(refiner: Any, name: str) -> bool:
    """Whether ``refiner.refine`` takes the keyword ``name`` (plugins written without it work)."""
    try:
        params = inspect.signature(refiner.refine).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def accepts_matches(refiner: Any) -> bool:
    """Whether ``refiner.refine`` takes the ``matches`` keyword (plugins written without it work)."""
    return accepts_keyword(refiner, "matches")
