"""Registry entries, backend selection and input validation of the rasterizer API."""

from __future__ import annotations

import importlib.util

import pytest
import torch

from pgpose import registry
from pgpose.errors import ShapeError, UnknownComponentError
from pgpose.render import pick_backend, rasterize


def test_backends_are_registered_and_buildable(scene):
    names = registry.list("rasterizer")
    assert {"auto", "cpu", "torch"} <= set(names)
    from pgpose.render.gsplat_backend import GSPLAT_AVAILABLE

    assert ("gsplat" in names) == GSPLAT_AVAILABLE
    s = scene(40, seed=0)
    ref = registry.build("rasterizer", "torch")(**s)
    for name in ("auto", "cpu"):
        out = registry.build("rasterizer", name)(**s)
        assert torch.allclose(out["rgb"], ref["rgb"], atol=1e-5), name


def test_auto_picks_cpu_on_cpu():
    assert pick_backend(torch.device("cpu")) == "cpu"
    expected = "gsplat" if registry.has("rasterizer", "gsplat") else "torch"
    assert pick_backend(torch.device("cuda")) == expected


def test_unknown_backend_lists_known(scene):
    with pytest.raises(UnknownComponentError, match="torch"):
        rasterize(**scene(3), backend="nope")


@pytest.mark.parametrize(
    "change,match",
    [
        (lambda s: s.update(means=s["means"][:, :2]), "means must have shape"),
        (lambda s: s.update(quats=s["quats"][:-1]), "quats must have shape"),
        (lambda s: s.update(colors=torch.zeros(3, 5, 3)), "K in 1, 4, 9, 16"),
        (lambda s: s.update(K=torch.eye(4)), "K must have shape"),
        (lambda s: s.update(width=0), "positive integers"),
        (lambda s: s.update(scales=s["scales"].double()), "dtype/device"),
    ],
)
def test_bad_inputs_raise_shape_errors(scene, change, match):
    s = scene(3)
    change(s)
    with pytest.raises(ShapeError, match=match):
        rasterize(**s, backend="torch")


def test_sh_degree_beyond_coefficients_raises(scene):
    with pytest.raises(ShapeError, match="sh_degree=2"):
        rasterize(**scene(3, sh_degree=1), sh_degree=2)


@pytest.mark.skipif(importlib.util.find_spec("gsplat") is None or not torch.cuda.is_available(),
                    reason="gsplat backend needs the gsplat package and CUDA")
def test_gsplat_close_to_reference(scene):  # pragma: no cover - needs CUDA
    s = {k: (v.cuda() if torch.is_tensor(v) else v) for k, v in scene(100, seed=0).items()}
    ref = rasterize(**s, backend="torch")
    out = rasterize(**s, backend="gsplat")
    assert (out["rgb"] - ref["rgb"]).abs().mean() < 1e-2
