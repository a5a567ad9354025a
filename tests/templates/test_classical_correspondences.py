"""Classical template-matching correspondence sources."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose import registry
from pgpose.errors import PgposeError
from pgpose.pose.toy import render_view
from pgpose.templates import load_templates


@pytest.mark.parametrize("name", ["sift", "orb", "akaze"])
def test_sources_run(toy_record, name) -> None:
    src = registry.build("correspondence", name)
    src.attach(toy_record)
    tpl = load_templates(toy_record)
    corr = src.correspond(tpl.rgb[3], tpl.K[3], tpl.mask[3])
    assert corr.pts3d.shape == (len(corr), 3) and corr.info["source"] == name


def test_matches_of_a_template_view_are_geometrically_right(toy_record) -> None:
    name = "sift"
    src = registry.build("correspondence", name)
    src.attach(toy_record)
    assert list((toy_record.path / "cache").glob(f"corr-{name}-*.npz"))  # cached descriptors
    tpl = load_templates(toy_record)
    i = 5
    # the query: template i's camera at twice the resolution
    K = tpl.K[i].copy()
    K[:2] *= 2
    img, mask = render_view(toy_record.gaussians, K, tpl.T_cam_obj[i], 128, 128)
    corr = src.correspond(img, K, mask)
    assert corr.pts2d.shape[1] == 2 and corr.pts3d.shape == (len(corr), 3) and corr.weights.shape == (len(corr),)
    assert corr.info["source"] == name and corr.info["matches"] == len(corr)
    assert len(corr) >= 8
    T = tpl.T_cam_obj[i]
    pc = corr.pts3d @ T[:3, :3].T + T[:3, 3]
    uv = pc @ K.T
    err = np.linalg.norm(uv[:, :2] / uv[:, 2:] - corr.pts2d, axis=1)
    assert np.mean(err < 6.0) > 0.5


def test_correspond_requires_attach() -> None:
    src = registry.build("correspondence", "sift")
    with pytest.raises(PgposeError, match="attach"):
        src.correspond(np.zeros((8, 8, 3), np.uint8), np.eye(3))


def test_superpoint_source_needs_weights() -> None:
    with pytest.raises(PgposeError, match="weights"):
        registry.build("correspondence", "superpoint")
