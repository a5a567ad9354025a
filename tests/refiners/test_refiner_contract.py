"""Every registered refiner: builds with defaults, attaches, returns a RefineResult."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pgpose import registry
from pgpose.config import describe
from pgpose.pose.toy import render_view
from pgpose.refiners import RefineResult
from pgpose.templates import look_at
from pgpose.types import check_pose

FAST = {"gs": {"sizes": [32], "iterations": [5]}}


@pytest.mark.parametrize("name", registry.list("refiner"))
def test_refiner_contract(toy_record, name) -> None:
    entry = registry.get("refiner", name)
    if entry.config is not None:
        assert all(help_ for *_, help_ in describe(entry.config))
        registry.build("refiner", name)  # defaults are valid
    ref = registry.build("refiner", name, FAST.get(name))
    ref.attach(toy_record)
    K = np.array([[150.0, 0, 32], [0, 150.0, 32], [0, 0, 1]])
    T = look_at(np.array([0.2, 0.1, 0.2]), np.zeros(3), np.array([0.0, 0, 1]))
    img, mask = render_view(toy_record.gaussians, K, T, 64, 64)
    res = ref.refine(img, K, mask, T)
    assert isinstance(res, RefineResult) and res.name == name and res.status == "ok"
    check_pose(res.T_cam_obj)
    json.dumps(res.summary())
