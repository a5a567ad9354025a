"""Training precision: float32 everywhere, or bfloat16 autocast where the CPU computes it natively.

On CPUs with native bfloat16 arithmetic (AVX512-BF16 or AMX tiles, recent x86 server parts)
oneDNN runs CorrNet's convolutions in bfloat16 about 1.8x faster than in float32; elsewhere
bfloat16 is emulated and slower, so ``auto`` keeps float32 there. Master weights, the optimiser
and the losses stay in float32 in both modes.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch

from pgpose.errors import ConfigError

#: Accepted values of ``corrnet.precision``.
PRECISIONS = ("auto", "float32", "bfloat16")


def native_bfloat16() -> bool:
    """Whether this CPU has native bfloat16 arithmetic (AVX512-BF16 or AMX) usable by oneDNN."""
    probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    try:
        native = any(bool(getattr(torch.cpu, p, lambda: False)()) for p in probes)
        return native and bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def resolve_precision(name: str) -> str:
    """``float32`` or ``bfloat16`` for a configured precision.

    Raises:
        ConfigError: ``name`` is not one of :data:`PRECISIONS`.
    """
    if name not in PRECISIONS:
        raise ConfigError(f"corrnet.precision must be one of {', '.join(PRECISIONS)}; got {name!r}")
    if name == "auto":
        return "bfloat16" if native_bfloat16() else "float32"
    return name


@contextlib.contextmanager
def autocast(precision: str) -> Iterator[None]:
    """CPU autocast to bfloat16 for ``precision == "bfloat16"``, a no-op for ``float32``."""
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bfloat16"):
        yield
