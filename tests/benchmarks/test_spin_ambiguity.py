"""The spin-ambiguity benchmark's test of a frame (``benchmarks/spin_ambiguity.py``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest


@pytest.fixture(scope="module")
def bench(benchmark_module):
    return benchmark_module("spin_ambiguity")


def test_a_failing_turn_that_fits_as_well_makes_the_frame_ambiguous(bench) -> None:
    angles = np.arange(0.0, 360.0, 30.0)
    errs = np.where(angles == 0.0, 0.02, 0.3)  # only the truth passes
    ious = np.full(len(angles), 0.90)
    ious[0] = 0.98
    assert bench.ambiguity(angles, ious, errs, 0.005) == (False, 0.0)
    ious[[2, 10]] = 0.978  # 60 and 300 degrees fit alike: 60 from the truth either way
    assert bench.ambiguity(angles, ious, errs, 0.005) == (True, 60.0)
    assert bench.ambiguity(angles, ious, errs, 0.001) == (False, 0.0)
    assert bench.ambiguity(angles, ious, np.full(len(angles), 0.3), 0.005) == (False, 0.0)  # no right turn


def test_the_toy_box_half_turn_about_z_is_ambiguous(bench, tmp_path) -> None:
    """A box's outline under a half turn about its z axis is its own, and ADD counts the turn."""
    from pgpose.eval.runner import model_points
    from pgpose.initializers.spin import SpinAxis
    from pgpose.initializers.verify import SilhouetteScorer
    from pgpose.pose import PosePipeline
    from pgpose.pose.toy import render_view, write_toy_record
    from pgpose.templates import TemplatesConfig, load_templates

    rec = write_toy_record(tmp_path / "toybox", per_metre=300.0, templates=TemplatesConfig(count=24, size=64))
    T = load_templates(rec).T_cam_obj[9].copy()
    K = np.array([[300.0, 0, 64.0], [0, 300.0, 64.0], [0, 0, 1]])
    _, mask = render_view(rec.gaussians, K, T, 128, 128)
    frame = SimpleNamespace(mask=lambda: mask, K=K, T_cam_obj=T)
    pipe = PosePipeline(rec, "full", query_segmenter="dataset")
    pipe.spin = SpinAxis(np.array([0.0, 0.0, 1.0]), rec.gaussians.means.detach().double().mean(0).numpy(), 0.03)
    scorer = SilhouetteScorer(size=pipe.working_size)
    scorer.attach(rec.gaussians)
    b = np.asarray(rec.meta.box3d, np.float64)
    obj = SimpleNamespace(model_path=None, box3d=b)
    angles, ious, errs = bench.frame_turns(pipe, scorer, frame, model_points(obj), float(rec.meta.diameter), 90.0, False)
    assert list(angles) == [0.0, 90.0, 180.0, 270.0]
    assert errs[0] < 1e-6 and errs[2] > 0.1 and ious[0] > 0.9
    amb, widest = bench.ambiguity(angles, ious, errs, 0.02)
    assert amb and widest == 180.0
