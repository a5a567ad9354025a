"""Surface meshes from oriented point clouds by screened Poisson reconstruction (pymeshlab).

pymeshlab is GPL-3.0 and therefore an optional dependency: install it with
``pip install pgpose[mesh]``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pgpose.errors import MissingDependencyError, ShapeError
from pgpose.representations.pointcloud import as_numpy


def poisson_mesh(points, normals, path: str | Path, *, depth: int = 8, samples_per_node: float = 1.5,
                 point_weight: float = 4.0, crop_to_points: bool = True) -> Path:
    """Reconstruct a watertight surface with screened Poisson and write it as a PLY mesh.

    Args:
        points: cloud positions (object frame, metres).
        normals: outward unit normals of the points (Poisson needs consistent orientation).
        path: output mesh file (``.ply``).
        depth: octree depth (resolution ~ extent / 2^depth).
        samples_per_node: minimum points per octree node (noise robustness).
        point_weight: screening weight (interpolation of the points).
        crop_to_points: remove faces outside the points' bounding box grown by 5%.

    Returns:
        The path written.

    Shape:
        - points: (N, 3)
        - normals: (N, 3)

    Raises:
        PgposeError: pymeshlab is not installed.
        ShapeError: mismatched shapes or fewer than 4 points.
    """
    try:
        import pymeshlab
    except ImportError:
        raise MissingDependencyError("poisson_mesh needs pymeshlab, which is optional: pip install pgpose[mesh]") from None
    P = as_numpy(points, "poisson_mesh.points", (None, 3))
    N = as_numpy(normals, "poisson_mesh.normals", P.shape)
    if len(P) < 4:
        raise ShapeError(f"poisson_mesh: need at least 4 points, got {len(P)}")
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=P, v_normals_matrix=N))
    ms.generate_surface_reconstruction_screened_poisson(
        depth=depth, samplespernode=samples_per_node, pointweight=point_weight, preclean=True
    )
    if crop_to_points:
        lo, hi = P.min(axis=0), P.max(axis=0)
        pad = 0.05 * (hi - lo)
        lo, hi = lo - pad, hi + pad
        m = ms.current_mesh()
        V, F = m.vertex_matrix(), m.face_matrix()
        inside = np.all((V >= lo) & (V <= hi), axis=1)
        F = F[inside[F].all(axis=1)]
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F))
        ms.meshing_remove_unreferenced_vertices()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ms.save_current_mesh(str(path), binary=True)
    return path
