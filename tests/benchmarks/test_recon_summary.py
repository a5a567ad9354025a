"""The reconstruction benchmark's summary over seeds and its depth-error figure (``benchmarks/recon.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest


@pytest.fixture(scope="module")
def recon(benchmark_module):
    return benchmark_module("recon")


def _row(recon, seed: int, obj: str, config: str, depth: float) -> dict:
    return {"seed": seed, "object": obj, "config": config, **{c: 1.0 for c in recon.COLUMNS}, "depth_err_pct": depth}


def test_one_seed_gives_object_rows_and_the_mean(recon):
    rows = [_row(recon, 0, "box", "vanilla", 2.0), _row(recon, 0, "box", "pgs", 1.0),
            _row(recon, 0, "wedge", "vanilla", 2.0), _row(recon, 0, "wedge", "pgs", 2.0)]
    out = recon.summarise(rows, ["vanilla", "pgs"])
    assert [(s["object"], s["config"]) for s in out] == [("box", "vanilla"), ("box", "pgs"), ("wedge", "vanilla"),
                                                          ("wedge", "pgs"), ("mean", "vanilla"), ("mean", "pgs")]
    mean_pgs = out[-1]
    assert mean_pgs["depth_err_pct"] == (1.5, 0.0)
    assert mean_pgs["vs_vanilla"] == (0.75, 0.0)
    assert out[1]["vs_vanilla"] == (0.5, 0.0)


def test_seeds_give_per_seed_means_and_a_spread_of_the_ratio(recon):
    rows = [_row(recon, 0, "box", "vanilla", 2.0), _row(recon, 0, "box", "pgs", 1.0),
            _row(recon, 1, "box", "vanilla", 4.0), _row(recon, 1, "box", "pgs", 3.0)]
    out = {(s["object"], s["config"]): s for s in recon.summarise(rows, ["vanilla", "pgs"])}
    assert set(out) == {("box", "vanilla"), ("box", "pgs"), ("mean seed 0", "vanilla"), ("mean seed 0", "pgs"),
                        ("mean seed 1", "vanilla"), ("mean seed 1", "pgs"), ("mean", "vanilla"), ("mean", "pgs")}
    assert out[("mean seed 1", "pgs")]["vs_vanilla"] == (0.75, 0.0)
    assert out[("mean seed 1", "pgs")]["n"] == 1 and out[("mean", "pgs")]["n"] == out[("box", "pgs")]["n"] == 2
    m, s = out[("mean", "pgs")]["vs_vanilla"]  # the ratio per seed (0.5, 0.75), not of the pooled means (4/6)
    assert m == pytest.approx(0.625) and s == pytest.approx(0.125)
    assert out[("mean", "pgs")]["depth_err_pct"] == (2.0, 1.0)


def test_without_vanilla_the_ratio_is_nan(recon):
    out = recon.summarise([_row(recon, 0, "box", "pgs", 1.0)], ["pgs"])
    assert all(math.isnan(s["vs_vanilla"][0]) for s in out)


def test_source_fingerprint_is_stable_hex(recon):
    a, b = recon.source_fingerprint(), recon.source_fingerprint()
    assert a == b and len(a) == 16 and int(a, 16) >= 0


def test_depth_figure_has_a_row_per_view_and_a_legend(recon):
    ref = np.full((32, 32, 3), 0.5)
    err = np.zeros((32, 32))
    err[:, 16:] = 2.0
    valid = np.ones((32, 32), bool)
    valid[:4] = False
    fig = recon.depth_figure([(ref, ref, err, valid), (ref, ref, -err, valid)], "box, full")
    assert fig.dtype == np.uint8 and fig.ndim == 3
    assert fig.shape[1] == 3 * 192  # reference, render, error
    assert fig.shape[0] == 2 * (192 + 22) + 22  # two views and the legend's line


def test_overrides_apply_to_every_config_or_to_the_one_named(recon):
    out = recon.config_overrides(["representation.iterations=10", "pgs:representation.coplanarity_weight=10"],
                                 ["vanilla", "pgs"])
    assert out == {"vanilla": ["representation.iterations=10"],
                   "pgs": ["representation.iterations=10", "representation.coplanarity_weight=10"]}
    assert recon.config_overrides(["pgs:x.y=a:b"], ["pgs"]) == {"pgs": ["x.y=a:b"]}  # a colon in the value stays


@pytest.mark.parametrize("bad, why", [("representation.iterations", "expected"),
                                      ("pgs-local-planes:representation.rounds=1", "not among the configs run")])
def test_a_malformed_override_or_an_unknown_config_is_named(recon, bad, why):
    with pytest.raises(ValueError, match=why):
        recon.config_overrides([bad], ["vanilla", "pgs"])


def test_builds_with_overrides_keep_their_results_apart(recon):
    plain = recon.run_stem(0, "0001-box", "pgs", [])
    assert plain == "seed0-0001-box-pgs"
    a = recon.run_stem(0, "0001-box", "pgs", ["representation.rounds=1"])
    b = recon.run_stem(0, "0001-box", "pgs", ["representation.rounds=2"])
    assert a.startswith(plain + "-") and a != b and a == recon.run_stem(0, "0001-box", "pgs", ["representation.rounds=1"])


def test_a_missing_ratio_prints_as_a_dash(recon):
    assert recon._fmt((float("nan"), 0.0), False, "x") == "–"
    assert recon._fmt((0.5, 0.1), True, "x") == "0.5x ± 0.1x"
