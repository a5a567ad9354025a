"""Tests of screened Poisson meshing (needs the optional pymeshlab)."""

from __future__ import annotations

import numpy as np
import pytest

from pgpose.representations.mesh import poisson_mesh
from pgpose.representations.pointcloud import chamfer


def test_poisson_sphere(tmp_path):
    pytest.importorskip("pymeshlab")
    trimesh = pytest.importorskip("trimesh")
    rng = np.random.default_rng(0)
    n = rng.normal(size=(3000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    path = poisson_mesh(0.05 * n, n, tmp_path / "mesh.ply", depth=6)
    mesh = trimesh.load(path)
    assert mesh.is_watertight and len(mesh.faces) > 500
    r = np.linalg.norm(mesh.vertices, axis=1)
    assert abs(np.median(r) - 0.05) < 0.003
    assert chamfer(mesh.vertices, 0.05 * n) < 0.003


def test_missing_pymeshlab_names_the_extra(monkeypatch, tmp_path):
    import sys

    from pgpose.errors import PgposeError

    monkeypatch.setitem(sys.modules, "pymeshlab", None)  # makes `import pymeshlab` fail
    with pytest.raises(PgposeError, match=r"pgpose\[mesh\]"):
        poisson_mesh(np.zeros((10, 3)), np.ones((10, 3)), tmp_path / "m.ply")
