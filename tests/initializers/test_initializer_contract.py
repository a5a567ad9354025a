"""Every registered initialiser: builds with defaults, attaches, returns an InitResult."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers_init import query_view

from pgpose import registry
from pgpose.config import describe
from pgpose.initializers import InitResult
from pgpose.types import check_pose


@pytest.mark.parametrize("name", registry.list("initializer"))
def test_initializer_contract(toy_record, name) -> None:
    entry = registry.get("initializer", name)
    if entry.config is not None:
        assert all(help_ for *_, help_ in describe(entry.config))  # every field documented
    init = registry.build("initializer", name)
    init.attach(toy_record)
    img, mask, K, _ = query_view(toy_record, 8, 20.0)
    res = init.initialize(img, K, mask)
    assert isinstance(res, InitResult)
    assert res.status == "ok" and res.seconds >= 0
    check_pose(res.T_cam_obj)
    json.dumps(res.summary())
    assert res.T_cam_obj[2, 3] > 0
    again = init.initialize(img, K, mask)
    np.testing.assert_array_equal(again.T_cam_obj, res.T_cam_obj)  # deterministic
