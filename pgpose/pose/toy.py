"""A toy object for tests and examples: flat Gaussians on the faces of a coloured box.

Every face has its own colour with a checker pattern, so the object has texture for keypoint
detectors and no rotational symmetry for pose tests. :func:`write_toy_record` writes it as an
object record (no templates: they are rendered on demand by :func:`pgpose.templates.load_templates`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from pgpose.record import ObjectRecord, RecordMeta, write_record
from pgpose.representations.gaussians import GaussianModel, rgb_to_sh0
from pgpose.templates import TEMPLATES_FILE, TemplatesConfig, render_templates
from pgpose.templates.stage import FALLBACK_DISTANCE

#: Default half extents of the toy box in metres (x, y, z).
HALF_EXTENTS = (0.04, 0.03, 0.02)

_FACE_COLOURS = np.array(
    [[0.85, 0.2, 0.2], [0.2, 0.75, 0.25], [0.2, 0.35, 0.9], [0.9, 0.8, 0.2], [0.8, 0.3, 0.8], [0.2, 0.8, 0.8]]
)


def box_corners(half: tuple[float, float, float] = HALF_EXTENTS) -> np.ndarray:
    """(8, 3) corners of the box ``[-hx, hx] x [-hy, hy] x [-hz, hz]``."""
    h = np.asarray(half, dtype=np.float64)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    return signs * h


def toy_box_gaussians(half: tuple[float, float, float] = HALF_EXTENTS, per_metre: float = 600.0,
                      checker: int = 4) -> GaussianModel:
    """Flat, opaque Gaussians tiling the six faces of a box.

    Args:
        half: half extents of the box in metres.
        per_metre: Gaussians per metre along each face edge.
        checker: checker cells along each face edge (colour modulation 0.55 / 1.0).

    Returns:
        A float32 model with SH degree 0 (shortest axis = face normal).
    """
    h = np.asarray(half, dtype=np.float64)
    means, scales, colours = [], [], []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        nu, nv = max(2, math.ceil(2 * h[u] * per_metre)), max(2, math.ceil(2 * h[v] * per_metre))
        gu = (np.arange(nu) + 0.5) / nu * 2 - 1
        gv = (np.arange(nv) + 0.5) / nv * 2 - 1
        U, V = np.meshgrid(gu, gv, indexing="ij")
        cell = ((np.floor((U + 1) / 2 * checker) + np.floor((V + 1) / 2 * checker)) % 2).ravel()
        for side, sign in enumerate((-1.0, 1.0)):
            p = np.zeros((U.size, 3))
            p[:, axis] = sign * h[axis]
            p[:, u] = U.ravel() * h[u]
            p[:, v] = V.ravel() * h[v]
            s = np.zeros((U.size, 3))
            s[:, axis] = 1e-4
            s[:, u] = 0.7 * 2 * h[u] / nu
            s[:, v] = 0.7 * 2 * h[v] / nv
            base = _FACE_COLOURS[2 * axis + side]
            colours.append(base[None] * np.where(cell[:, None] > 0, 1.0, 0.55))
            means.append(p)
            scales.append(s)
    means_t = torch.tensor(np.concatenate(means), dtype=torch.float32)
    n = means_t.shape[0]
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1.0
    sh = rgb_to_sh0(torch.tensor(np.concatenate(colours), dtype=torch.float32))[:, None, :]
    return GaussianModel(means_t, quats, torch.tensor(np.log(np.concatenate(scales)), dtype=torch.float32),
                         torch.full((n,), 4.0), sh.contiguous())


def write_toy_record(dest: str | Path, half: tuple[float, float, float] = HALF_EXTENTS, per_metre: float = 600.0,
                     name: str = "toybox", templates: TemplatesConfig | None = None) -> ObjectRecord:
    """Write the toy box as an object record at ``dest`` (see :func:`toy_box_gaussians`).

    Args:
        dest: record folder (e.g. ``RecordStore.path_for(name, key)``).
        half: half extents of the box in metres.
        per_metre: Gaussian density.
        name: object name.
        templates: when given, templates rendered with these settings are stored in the record
            (``templates.npz``, looking at the centre from 3 diameters); otherwise they are
            rendered on demand by :func:`pgpose.templates.load_templates`.
    """
    corners = box_corners(half)
    gaussians = toy_box_gaussians(half, per_metre)
    diameter = float(2 * np.linalg.norm(half))
    K = np.array([[200.0, 0.0, 64.0], [0.0, 200.0, 64.0], [0.0, 0.0, 1.0]])
    meta = RecordMeta(object_name=name, variant={"name": "toy", "components": {"representation": "toy"}}, seed=0,
                      source="toy", intrinsics=K, box3d=corners, diameter=diameter, symmetric=False,
                      info={"image_size": [128, 128]})
    extras = {}
    if templates is not None:
        tpl = render_templates(gaussians, np.zeros(3), FALLBACK_DISTANCE * diameter, diameter, templates)
        extras[TEMPLATES_FILE] = tpl.to_arrays()
    return write_record(dest, meta, gaussians, extras=extras)


@torch.no_grad()
def render_view(gaussians: GaussianModel, K: np.ndarray, T_cam_obj: np.ndarray, width: int, height: int,
                background: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A query-like view of Gaussians: uint8 RGB over ``background`` and its mask.

    Args:
        gaussians: the object.
        K: (3, 3) intrinsics.
        T_cam_obj: (4, 4) pose.
        width: image width.
        height: image height.
        background: (H, W, 3) uint8 image behind the object (default black).

    Returns:
        ``(image (H, W, 3) uint8, mask (H, W) bool)`` with the mask ``alpha > 0.5``.
    """
    from pgpose.render import rasterize

    g = gaussians
    out = rasterize(g.means, g.quats, g.scales, g.opacities, g.sh, torch.as_tensor(K, dtype=torch.float32),
                    torch.as_tensor(T_cam_obj, dtype=torch.float32), width, height)
    alpha = out["alpha"].numpy()[..., None]
    rgb = out["rgb"].numpy()
    if background is not None:
        rgb = rgb + (1.0 - alpha) * (np.asarray(background, np.float32) / 255.0)
    return np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8), alpha[..., 0] > 0.5
