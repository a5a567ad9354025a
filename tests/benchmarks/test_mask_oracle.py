"""The mask-oracle benchmark's whole silhouette and its table (``benchmarks/mask_oracle.py``)."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def bench(benchmark_module):
    return benchmark_module("mask_oracle")


def _square_mesh(half: float = 0.05):
    """Two triangles: a square of side ``2 half`` in the object's z = 0 plane."""
    v = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], np.float64)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_the_whole_silhouette_is_the_projected_mesh(bench) -> None:
    v, f = _square_mesh()
    K = np.array([[200.0, 0, 32.0], [0, 200.0, 32.0], [0, 0, 1]])
    T = np.eye(4)
    T[2, 3] = 1.0  # 1 m in front: the square spans 20 px, pixels 22..41
    m = bench.whole_silhouette(v, f, K, T, (64, 64))
    ii, jj = np.nonzero(m)
    assert (ii.min(), ii.max(), jj.min(), jj.max()) == (22, 41, 22, 41) and m.sum() == 400
    T[0, 3] = 0.05  # 10 px to the right
    assert np.array_equal(bench.whole_silhouette(v, f, K, T, (64, 64)), np.roll(m, 10, axis=1))
    T[2, 3] = -1.0
    with pytest.raises(ValueError, match="behind the camera"):
        bench.whole_silhouette(v, f, K, T, (64, 64))


def test_hidden_share_and_the_table(bench) -> None:
    whole = np.zeros((10, 10), bool)
    whole[2:8, 2:8] = True
    visible = whole.copy()
    visible[:, 5:] = False
    assert bench.hidden_share(visible, whole) == pytest.approx(0.5)
    assert bench.hidden_share(visible, np.zeros_like(whole)) == 0.0
    rows = [{"object": "box", "sequence": "box-2", "frame": i, "mask": m, "hidden": h, "refined_right": r, "init_right": r}
            for i, h in ((0, 0.0), (1, 0.3)) for m, r in (("visible", i == 0), ("whole", True))]
    header, table = bench.summarise(rows, ["visible", "whole"], 0.05)
    assert header[2:4] == ["visible: refined / initial", "whole: refined / initial"]
    assert table[0] == ["box", "2 (1)", "50.0 / 50.0", "100.0 / 100.0", "0.0", "100.0"]
    assert table[-1][0] == "all" and table[-1][1:] == table[0][1:]
