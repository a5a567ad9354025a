"""Procedural everyday low-texture objects, built from trimesh primitives.

Each family builds a :class:`SynthShape` of a few parts (each one material), sized about 8-25 cm,
centred on its bounding box with +z up. Curved parts get smooth vertex normals; creases sharper
than 35 degrees stay sharp.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import product

import numpy as np
import trimesh
from trimesh import creation

from pgpose.data.synth.materials import Material, random_material, tinted
from pgpose.errors import ConfigError


@dataclass
class Part:
    """One part of a shape: a mesh with one material."""

    mesh: trimesh.Trimesh
    material: Material


@dataclass
class SynthShape:
    """A procedural object.

    Attributes:
        family: shape family name (the object name, e.g. ``bottle``).
        category: the category written in the folder name (e.g. ``bottle``, ``carton``).
        symmetric: whether the object has a rotational symmetry (ADD-S applies).
        vertices: (V, 3) vertices in the object frame, metres.
        faces: (F, 3) triangle vertex indices.
        vertex_normals: (V, 3) shading normals (vertices are split at sharp creases).
        face_part: (F,) index of the part of each face.
        materials: one material per part.
    """

    family: str
    category: str
    symmetric: bool
    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray
    face_part: np.ndarray
    materials: list[Material]

    def mesh(self) -> trimesh.Trimesh:
        """The triangle mesh (vertices kept as they are, not merged)."""
        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def box3d(self) -> np.ndarray:
        """(8, 3) corners of the axis-aligned bounding box; corner ``4*ix + 2*iy + iz`` picks min/max."""
        lo, hi = self.vertices.min(0), self.vertices.max(0)
        return np.array([[(lo, hi)[ix][0], (lo, hi)[iy][1], (lo, hi)[iz][2]] for ix, iy, iz in product((0, 1), repeat=3)])

    def model_ply(self) -> bytes:
        """The evaluation model as binary PLY bytes (coincident vertices merged)."""
        m = trimesh.Trimesh(self.vertices, self.faces, process=True)
        return trimesh.exchange.ply.export_ply(m, encoding="binary", include_attributes=False)


def _assemble(family: str, category: str, symmetric: bool, parts: list[Part]) -> SynthShape:
    verts, faces, normals, face_part = [], [], [], []
    offset = 0
    for k, part in enumerate(parts):
        m = trimesh.graph.smooth_shade(part.mesh, angle=np.radians(35))
        verts.append(np.asarray(m.vertices))
        faces.append(np.asarray(m.faces) + offset)
        normals.append(np.asarray(m.vertex_normals))
        face_part.append(np.full(len(m.faces), k))
        offset += len(m.vertices)
    v = np.concatenate(verts)
    v = v - (v.min(0) + v.max(0)) / 2
    return SynthShape(
        family, category, symmetric, v, np.concatenate(faces), np.concatenate(normals),
        np.concatenate(face_part), [p.material for p in parts],
    )


def _revolve(profile: list[tuple[float, float]], sections: int = 64) -> trimesh.Trimesh:
    """Surface of revolution about +z of an (r, z) profile."""
    return creation.revolve(np.asarray(profile, dtype=np.float64), sections=sections)


def _moved(m: trimesh.Trimesh, xyz: tuple[float, float, float]) -> trimesh.Trimesh:
    m = m.copy()
    m.apply_translation(xyz)
    return m


def make_box(rng: np.random.Generator) -> SynthShape:
    """A carton: a box with a small spout of a slightly different colour near one corner."""
    dx, dy, dz = rng.uniform(0.06, 0.12), rng.uniform(0.05, 0.09), rng.uniform(0.10, 0.22)
    mat = random_material(rng, "paper")
    r = rng.uniform(0.010, 0.014)
    spout = _moved(creation.cylinder(r, 0.014, sections=32), (dx / 2 - 2 * r, dy / 2 - 2 * r, dz / 2 + 0.007))
    cap = random_material(rng, "plastic")
    return _assemble("box", "carton", False, [Part(creation.box((dx, dy, dz)), mat), Part(spout, cap)])


def make_bracket(rng: np.random.Generator) -> SynthShape:
    """An L-bracket: two plates at a right angle, metallic."""
    a, b, w, t = rng.uniform(0.08, 0.15), rng.uniform(0.06, 0.12), rng.uniform(0.04, 0.08), rng.uniform(0.008, 0.015)
    mat = random_material(rng, "metal")
    base = _moved(creation.box((a, w, t)), (a / 2, 0, t / 2))
    wall = _moved(creation.box((t, w, b - t)), (t / 2, 0, t + (b - t) / 2))
    return _assemble("bracket", "hardware", False, [Part(base, mat), Part(wall, mat)])


def make_wedge(rng: np.random.Generator) -> SynthShape:
    """A door wedge: a prism over a right-angled triangle."""
    length, h, w = rng.uniform(0.10, 0.18), rng.uniform(0.03, 0.06), rng.uniform(0.05, 0.08)
    pts = np.array([[x, y, z] for y in (-w / 2, w / 2) for x, z in ((0, 0), (length, 0), (0, h))])
    mesh = trimesh.convex.convex_hull(pts)
    return _assemble("wedge", "doorstop", False, [Part(mesh, random_material(rng, "plastic"))])


def make_cylinder(rng: np.random.Generator) -> SynthShape:
    """A can: a cylinder with bevelled rims and a metal lid (rotationally symmetric)."""
    r, h, bev = rng.uniform(0.03, 0.045), rng.uniform(0.08, 0.15), 0.004
    body = _revolve([(0, 0), (r - bev, 0), (r, bev), (r, h - bev), (r - bev, h), (0, h)])
    lid = _revolve([(0, h), (r - bev - 0.001, h), (r - bev - 0.001, h + 0.002), (0, h + 0.002)])
    return _assemble("cylinder", "can", True, [Part(body, random_material(rng, "plastic")), Part(lid, random_material(rng, "metal"))])


def make_bottle(rng: np.random.Generator) -> SynthShape:
    """A bottle: body, shoulder, neck and a cap of another colour (rotationally symmetric)."""
    r, hb = rng.uniform(0.03, 0.045), rng.uniform(0.09, 0.15)
    rn, hs, hn = rng.uniform(0.011, 0.015), rng.uniform(0.025, 0.04), rng.uniform(0.015, 0.03)
    shoulder = [(r - (r - rn) * (1 - np.cos(np.pi * s / 2)), hb + hs * np.sin(np.pi * s / 2)) for s in np.linspace(0, 1, 8)[1:]]
    body = _revolve([(0, 0), (r - 0.004, 0), (r, 0.004), (r, hb)] + shoulder + [(rn, hb + hs + hn), (0, hb + hs + hn)])
    z0 = hb + hs + hn
    cap = _revolve([(0, z0), (rn + 0.002, z0), (rn + 0.002, z0 + 0.018), (0, z0 + 0.018)], sections=48)
    body_mat = random_material(rng, "plastic")
    return _assemble("bottle", "bottle", True, [Part(body, body_mat), Part(cap, random_material(rng, "plastic"))])


def make_mug(rng: np.random.Generator) -> SynthShape:
    """A mug: an open cylindrical cup with a wall thickness and a handle."""
    R, H, t = rng.uniform(0.035, 0.05), rng.uniform(0.08, 0.11), rng.uniform(0.004, 0.007)
    cup = _revolve([(0, 0), (R - 0.003, 0), (R, 0.003), (R, H), (R - t, H), (R - t, t), (0, t)])
    hr = rng.uniform(0.022, 0.03)
    torus = creation.torus(major_radius=hr, minor_radius=rng.uniform(0.005, 0.007), major_sections=48, minor_sections=16)
    torus.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    torus.apply_translation((R, 0, H / 2))
    keep = torus.triangles_center[:, 0] > R - 0.002
    handle = trimesh.Trimesh(torus.vertices, torus.faces[keep], process=False)
    mat = random_material(rng, "ceramic")
    return _assemble("mug", "mug", False, [Part(cup, mat), Part(handle, mat)])


def make_tube(rng: np.random.Generator) -> SynthShape:
    """A pipe section: a hollow tube (rotationally symmetric)."""
    length, ro = rng.uniform(0.10, 0.22), rng.uniform(0.015, 0.03)
    ri = ro - rng.uniform(0.003, 0.006)
    tube = _revolve([(ri, 0), (ro, 0), (ro, length), (ri, length)])
    return _assemble("tube", "pipe", True, [Part(tube, random_material(rng, rng.choice(["plastic", "metal"])))])


def make_hammer(rng: np.random.Generator) -> SynthShape:
    """A hammer-like tool: a handle and a head with a flat face on one side and a claw on the other."""
    hl, hr = rng.uniform(0.16, 0.24), rng.uniform(0.011, 0.015)
    handle = _revolve([(0, 0), (hr * 0.9, 0), (hr, 0.01), (hr * 0.85, hl), (0, hl)], sections=40)
    hs, face_len, claw_len = rng.uniform(0.022, 0.028), rng.uniform(0.035, 0.05), rng.uniform(0.04, 0.06)
    head = _moved(creation.box((face_len, hs, hs)), (face_len / 2, 0, hl + hs / 2))
    claw_pts = np.array(
        [[0, y, hl + z] for y in (-hs / 2, hs / 2) for z in (0, hs)]
        + [[-claw_len, y, hl + hs * 0.25] for y in (-hs / 4, hs / 4)]
        + [[-claw_len, y, hl + hs * 0.55] for y in (-hs / 4, hs / 4)]
    )
    claw = trimesh.convex.convex_hull(claw_pts)
    metal = random_material(rng, "metal")
    grip = random_material(rng, rng.choice(["wood", "plastic"]))
    return _assemble("hammer", "tool", False, [Part(handle, grip), Part(head, metal), Part(claw, tinted(metal, rng, 0.05))])


#: Shape families by name.
FAMILIES: dict[str, Callable[[np.random.Generator], SynthShape]] = {
    "box": make_box,
    "bracket": make_bracket,
    "wedge": make_wedge,
    "cylinder": make_cylinder,
    "bottle": make_bottle,
    "mug": make_mug,
    "tube": make_tube,
    "hammer": make_hammer,
}


def make_shape(family: str, rng: np.random.Generator) -> SynthShape:
    """Build one object of ``family`` with random dimensions and materials.

    Raises:
        ConfigError: unknown family (the known ones are listed).
    """
    if family not in FAMILIES:
        raise ConfigError(f"unknown shape family {family!r}; known families: {', '.join(FAMILIES)}")
    return FAMILIES[family](rng)
