"""What every representation component returns, and the checkpoint hook it is given."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from pgpose.representations.gaussians import GaussianModel


class Checkpointer(Protocol):
    """Saves and restores named training states atomically (:class:`pgpose.record.Checkpoints`)."""

    def save_checkpoint(self, name: str, state: Any) -> Any: ...

    def has_checkpoint(self, name: str) -> bool: ...

    def load_checkpoint(self, name: str) -> Any: ...


class NoCheckpoints:
    """A :class:`Checkpointer` that keeps nothing."""

    def save_checkpoint(self, name: str, state: Any) -> None:
        return None

    def has_checkpoint(self, name: str) -> bool:
        return False

    def load_checkpoint(self, name: str) -> Any:
        raise KeyError(name)


#: ``progress(stage, step, total, logs)``: called after each training step.
Progress = Callable[[str, int, int, dict[str, float]], None]


@dataclass
class FitResult:
    """The outcome of fitting a representation.

    Attributes:
        gaussians: the trained Gaussians.
        planes: the detected plane set (planar GS), or None.
        stats: numbers worth keeping in the record's metadata (losses, counts, times).
    """

    gaussians: GaussianModel
    planes: Any = None
    stats: dict[str, Any] = field(default_factory=dict)
