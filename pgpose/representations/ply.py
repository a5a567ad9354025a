"""PLY files of Gaussians (the standard 3DGS layout) and of point clouds, without dependencies.

Gaussian PLY, as written by the original 3DGS code and read by common splat viewers: binary
little endian, one ``vertex`` element with float32 properties, in this order::

    x y z nx ny nz f_dc_0 f_dc_1 f_dc_2 f_rest_0 ... f_rest_{3((d+1)^2-1)-1}
    opacity scale_0 scale_1 scale_2 rot_0 rot_1 rot_2 rot_3

``nx ny nz`` are zeros, ``opacity`` is the logit, ``scale_*`` are log scales, ``rot_*`` is the
quaternion ``(w, x, y, z)`` and ``f_rest`` is stored channel-major: all higher-order
coefficients of red, then green, then blue (``f_rest[c * (K-1) + j] = sh[j+1, c]``).

Point-cloud PLY: ``x y z`` (float32), optional ``nx ny nz`` (float32), optional
``red green blue`` (uchar).

Reading accepts binary (both byte orders) and ASCII files whose first element is ``vertex``
with scalar properties; anything else, a missing property or a truncated body raises
:class:`~pgpose.errors.RecordError` naming the file.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from pgpose.errors import RecordError
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.pointcloud import PointCloud

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_NP_TO_PLY = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint", "f4": "float", "f8": "double"}
_FORMATS = {"binary_little_endian": "<", "binary_big_endian": ">", "ascii": None}


def gaussian_property_names(sh_degree: int) -> list[str]:
    """Vertex property names of the 3DGS layout for SH degree ``sh_degree``, in file order."""
    n_rest = 3 * ((sh_degree + 1) ** 2 - 1)
    return (
        ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
        + [f"f_rest_{i}" for i in range(n_rest)]
        + ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    )


def write_ply_vertices(path: str | Path, vertices: np.ndarray) -> Path:
    """Write a structured array as the ``vertex`` element of a binary little-endian PLY.

    Args:
        path: destination file (parent folders are created).
        vertices: structured array whose fields become properties, in field order.

    Returns:
        The path written.

    Shape:
        - vertices: (N,)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    le = vertices.dtype.newbyteorder("<")
    data = vertices.astype(le, copy=False)
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(data)}"]
    for name in data.dtype.names:
        header.append(f"property {_NP_TO_PLY[data.dtype[name].str[1:]]} {name}")
    header.append("end_header")
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(data.tobytes())
    return path


def read_ply_vertices(path: str | Path) -> np.ndarray:
    """Read the ``vertex`` element of a PLY file as a structured array.

    Returns:
        (N,) structured array with the file's vertex properties as fields.

    Raises:
        RecordError: missing file, malformed header, unsupported format or list properties in
            the vertex element, or a body shorter than the header announces.
    """
    path = Path(path)
    if not path.is_file():
        raise RecordError(path, "PLY file not found")
    raw = path.read_bytes()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise RecordError(path, "not a PLY file (expected a 'ply' header ending in 'end_header')")
    newline = raw.find(b"\n", end)
    body_start = len(raw) if newline < 0 else newline + 1
    lines = raw[:end].decode("ascii", errors="replace").splitlines()
    fmt, count, props, element = None, None, [], None
    for line in lines[1:]:
        tok = line.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format":
            if len(tok) < 2 or tok[1] not in _FORMATS:
                raise RecordError(path, f"unsupported PLY format {line!r}; expected one of {sorted(_FORMATS)}")
            fmt = tok[1]
        elif tok[0] == "element":
            if element is None and tok[1:2] != ["vertex"]:
                raise RecordError(path, f"first PLY element must be 'vertex', got {line!r}")
            if element == "vertex":
                break  # later elements (faces ...) are not read
            try:
                element, count = tok[1], int(tok[2])
            except (IndexError, ValueError):
                raise RecordError(path, f"malformed PLY element line {line!r}") from None
        elif tok[0] == "property" and element == "vertex":
            if len(tok) < 3:
                raise RecordError(path, f"malformed PLY property line {line!r}")
            if tok[1] == "list":
                raise RecordError(path, f"list property in the vertex element is not supported: {line!r}")
            if tok[1] not in _PLY_TYPES:
                raise RecordError(path, f"unknown PLY property type in {line!r}")
            props.append((tok[2], _PLY_TYPES[tok[1]]))
    if fmt is None or count is None:
        raise RecordError(path, "PLY header lacks a 'format' line or a 'vertex' element")
    order = _FORMATS[fmt]
    if order is None:
        dtype = np.dtype([(n, t) for n, t in props])
        text = raw[body_start:].decode("ascii", errors="replace").split()
        need = count * len(props)
        if len(text) < need:
            raise RecordError(path, f"truncated ASCII PLY: expected {count} vertices x {len(props)} values, got {len(text)} values")
        table = np.asarray(text[:need], dtype=np.float64).reshape(count, len(props))
        out = np.empty(count, dtype=dtype)
        for i, (n, _) in enumerate(props):
            out[n] = table[:, i]
        return out
    dtype = np.dtype([(n, order + t) for n, t in props])
    need = count * dtype.itemsize
    have = len(raw) - body_start
    if have < need:
        raise RecordError(
            path, f"truncated PLY: expected {count} vertices x {dtype.itemsize} bytes = {need} bytes after the header, got {have}"
        )
    return np.frombuffer(raw, dtype=dtype, count=count, offset=body_start).copy()


def _require(path: Path, v: np.ndarray, names: list[str], what: str) -> None:
    missing = [n for n in names if n not in v.dtype.names]
    if missing:
        raise RecordError(path, f"{what}: missing vertex properties {missing} (expected {names[:12]}{' ...' if len(names) > 12 else ''})")


def write_gaussians_ply(path: str | Path, model: GaussianModel) -> Path:
    """Write Gaussians in the standard 3DGS PLY layout (see the module docstring).

    Args:
        path: destination file.
        model: the Gaussians; raw (pre-activation) values are stored.

    Returns:
        The path written.
    """
    g = model.detach().to("cpu", torch.float32)
    n, k = g.num, g.sh.shape[1]
    names = gaussian_property_names(g.sh_degree)
    cols = [
        g.means.numpy(),
        np.zeros((n, 3), np.float32),
        g.sh[:, 0, :].numpy(),
        g.sh[:, 1:, :].transpose(1, 2).reshape(n, 3 * (k - 1)).numpy(),
        g.opacity_logits[:, None].numpy(),
        g.log_scales.numpy(),
        g.quats.numpy(),
    ]
    table = np.concatenate(cols, axis=1).astype(np.float32)
    vertices = np.empty(n, dtype=[(name, "<f4") for name in names])
    for i, name in enumerate(names):
        vertices[name] = table[:, i]
    return write_ply_vertices(path, vertices)


def read_gaussians_ply(path: str | Path) -> GaussianModel:
    """Read Gaussians written in the 3DGS PLY layout (any SH degree, any property order).

    Returns:
        A float32 CPU :class:`GaussianModel`.

    Raises:
        RecordError: unreadable/truncated file, or missing 3DGS properties (the message names
            them), or an ``f_rest`` count that is not ``3((d+1)^2 - 1)``.
    """
    path = Path(path)
    v = read_ply_vertices(path)
    names = v.dtype.names
    n_rest = sum(1 for p in names if p.startswith("f_rest_"))
    k = n_rest // 3 + 1
    if n_rest % 3 or math.isqrt(k) ** 2 != k:
        raise RecordError(path, f"Gaussian PLY has {n_rest} f_rest properties; expected 3((d+1)^2 - 1) (0, 9, 24 or 45)")
    expected = gaussian_property_names(math.isqrt(k) - 1)
    _require(path, v, expected, "Gaussian PLY")

    def cols(ns: list[str]) -> torch.Tensor:
        return torch.from_numpy(np.stack([v[c].astype(np.float32) for c in ns], axis=1))

    n = len(v)
    sh = torch.empty(n, k, 3)
    sh[:, 0] = cols(["f_dc_0", "f_dc_1", "f_dc_2"])
    if k > 1:
        sh[:, 1:] = cols([f"f_rest_{i}" for i in range(n_rest)]).reshape(n, 3, k - 1).transpose(1, 2)
    return GaussianModel(
        means=cols(["x", "y", "z"]),
        quats=cols(["rot_0", "rot_1", "rot_2", "rot_3"]),
        log_scales=cols(["scale_0", "scale_1", "scale_2"]),
        opacity_logits=cols(["opacity"])[:, 0],
        sh=sh,
    )


def write_points_ply(path: str | Path, cloud: PointCloud) -> Path:
    """Write a point cloud PLY: ``x y z`` [``nx ny nz``] [``red green blue`` uchar].

    Returns:
        The path written.
    """
    fields = [(c, "<f4") for c in ("x", "y", "z")]
    if cloud.normals is not None:
        fields += [(c, "<f4") for c in ("nx", "ny", "nz")]
    if cloud.colors is not None:
        fields += [(c, "u1") for c in ("red", "green", "blue")]
    vertices = np.empty(len(cloud), dtype=fields)
    for i, c in enumerate("xyz"):
        vertices[c] = cloud.points[:, i]
    if cloud.normals is not None:
        for i, c in enumerate(("nx", "ny", "nz")):
            vertices[c] = cloud.normals[:, i]
    if cloud.colors is not None:
        for i, c in enumerate(("red", "green", "blue")):
            vertices[c] = cloud.colors[:, i]
    return write_ply_vertices(path, vertices)


def read_points_ply(path: str | Path) -> PointCloud:
    """Read a point-cloud PLY; normals and colours are read when all their properties exist.

    Raises:
        RecordError: unreadable/truncated file or no ``x y z`` properties.
    """
    path = Path(path)
    v = read_ply_vertices(path)
    _require(path, v, ["x", "y", "z"], "point-cloud PLY")
    names = set(v.dtype.names)

    def stack(ns: tuple[str, ...], dtype) -> np.ndarray | None:
        if not names.issuperset(ns):
            return None
        return np.stack([v[c] for c in ns], axis=1).astype(dtype)

    return PointCloud(
        stack(("x", "y", "z"), np.float32),
        stack(("nx", "ny", "nz"), np.float32),
        stack(("red", "green", "blue"), np.uint8),
    )
