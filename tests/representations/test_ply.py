"""Tests of the 3DGS and point-cloud PLY readers and writers."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pgpose.errors import RecordError
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.ply import (
    gaussian_property_names,
    read_gaussians_ply,
    read_ply_vertices,
    read_points_ply,
    write_gaussians_ply,
    write_ply_vertices,
    write_points_ply,
)
from pgpose.representations.pointcloud import PointCloud


def model(n: int = 40, degree: int = 3) -> GaussianModel:
    g = torch.Generator().manual_seed(3)
    k = (degree + 1) ** 2
    return GaussianModel(
        torch.randn(n, 3, generator=g), torch.randn(n, 4, generator=g), torch.randn(n, 3, generator=g),
        torch.randn(n, generator=g), torch.randn(n, k, 3, generator=g),
    )


def test_property_order_of_3dgs_layout():
    names = gaussian_property_names(3)
    assert names[:9] == ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    assert names[9:54] == [f"f_rest_{i}" for i in range(45)]
    assert names[54:] == ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    assert len(gaussian_property_names(0)) == 17


@pytest.mark.parametrize("degree", [0, 1, 3])
def test_gaussian_roundtrip(tmp_path, degree):
    m = model(degree=degree)
    path = write_gaussians_ply(tmp_path / "g.ply", m)
    header = path.read_bytes().split(b"end_header")[0].decode()
    assert "format binary_little_endian 1.0" in header and "element vertex 40" in header
    props = [line.split()[-1] for line in header.splitlines() if line.startswith("property")]
    assert props == gaussian_property_names(degree)
    assert all(line.startswith("property float ") for line in header.splitlines() if line.startswith("property"))
    r = read_gaussians_ply(path)
    for name, t in m.tensors().items():
        assert torch.equal(getattr(r, name), t), name


def test_f_rest_is_channel_major(tmp_path):
    m = model(2, degree=1)
    v = read_ply_vertices(write_gaussians_ply(tmp_path / "g.ply", m))
    # f_rest_{c*3 + j} = sh[j+1, c] for K-1 = 3 higher coefficients.
    for c in range(3):
        for j in range(3):
            assert v[f"f_rest_{c * 3 + j}"][0] == pytest.approx(float(m.sh[0, j + 1, c]))
    assert v["opacity"][1] == pytest.approx(float(m.opacity_logits[1]))
    assert v["rot_0"][0] == pytest.approx(float(m.quats[0, 0]))


def test_truncated_and_missing_property(tmp_path):
    path = write_gaussians_ply(tmp_path / "g.ply", model())
    data = path.read_bytes()
    (tmp_path / "t.ply").write_bytes(data[:-10])
    with pytest.raises(RecordError, match=r"t\.ply.*truncated"):
        read_gaussians_ply(tmp_path / "t.ply")
    v = read_ply_vertices(path)
    keep = [n for n in v.dtype.names if n != "scale_1"]
    write_ply_vertices(tmp_path / "m.ply", v[keep].copy())
    with pytest.raises(RecordError, match="scale_1"):
        read_gaussians_ply(tmp_path / "m.ply")
    (tmp_path / "x.ply").write_bytes(b"hello")
    with pytest.raises(RecordError, match="not a PLY"):
        read_ply_vertices(tmp_path / "x.ply")
    with pytest.raises(RecordError, match="not found"):
        read_ply_vertices(tmp_path / "none.ply")


def test_points_roundtrip_and_ascii(tmp_path):
    rng = np.random.default_rng(0)
    pc = PointCloud(rng.normal(size=(30, 3)), rng.normal(size=(30, 3)), rng.integers(0, 256, (30, 3), dtype=np.uint8))
    r = read_points_ply(write_points_ply(tmp_path / "p.ply", pc))
    assert np.array_equal(r.points, pc.points) and np.array_equal(r.normals, pc.normals)
    assert np.array_equal(r.colors, pc.colors)
    bare = read_points_ply(write_points_ply(tmp_path / "q.ply", PointCloud(pc.points)))
    assert bare.normals is None and bare.colors is None
    text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n" \
           "element face 0\nproperty list uchar int vertex_indices\nend_header\n0 1 2\n3 4 5\n"
    (tmp_path / "a.ply").write_text(text)
    assert np.array_equal(read_points_ply(tmp_path / "a.ply").points, [[0, 1, 2], [3, 4, 5]])
