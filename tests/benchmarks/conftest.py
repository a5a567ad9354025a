"""Loading a benchmark script (``benchmarks/<name>.py``) as a module for its tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def load_benchmark(name: str) -> ModuleType:
    """The script ``benchmarks/<name>.py`` as a module (its own ``sys.path`` change undone)."""
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCHMARKS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    path = list(sys.path)
    try:
        spec.loader.exec_module(mod)  # the scripts put benchmarks/ on sys.path for their helpers
    finally:
        sys.path[:] = path
    return mod


@pytest.fixture(scope="session")
def benchmark_module():
    """:func:`load_benchmark`, for the tests' module fixtures."""
    return load_benchmark
