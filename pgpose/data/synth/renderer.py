"""Ray-casting renderer of the synthetic objects (trimesh meshes, Embree ray queries via embreex).

Deliberately independent of pgpose's Gaussian rasterizer: the data must not share code with what
it tests. One ray per pixel goes through the pixel centre ``(i + 0.5, j + 0.5)`` (pixel-edge
convention, the one :meth:`pgpose.types.Camera.scaled` assumes). Pixels on silhouettes and part
boundaries are re-rendered with 2x2 sub-pixel rays for anti-aliasing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from pgpose.data.synth.materials import Lighting, linear_to_srgb, shade
from pgpose.data.synth.shapes import SynthShape


@dataclass
class RenderResult:
    """A rendered object image (before the background is composited), inside a pixel window.

    Attributes:
        roi: ``(x0, y0, x1, y1)`` window of the image the arrays cover; outside it the object is absent.
        color: (y1-y0, x1-x0, 3) float32 sRGB colour of the object where ``coverage > 0``.
        coverage: (y1-y0, x1-x0) float32 fraction of each pixel covered by the object.
        hit: (y1-y0, x1-x0) bool, whether the ray through the pixel centre hits the object.
        width: full image width.
        height: full image height.
    """

    roi: tuple[int, int, int, int]
    color: np.ndarray
    coverage: np.ndarray
    hit: np.ndarray
    width: int
    height: int

    @property
    def window(self) -> tuple[slice, slice]:
        """Slices of the window in the full (height, width) image."""
        x0, y0, x1, y1 = self.roi
        return slice(y0, y1), slice(x0, x1)

    def full_hit(self) -> np.ndarray:
        """(height, width) bool hit mask of the whole image."""
        out = np.zeros((self.height, self.width), dtype=bool)
        out[self.window] = self.hit
        return out


class RayCaster:
    """Renders one :class:`SynthShape` with Blinn-Phong shading.

    Args:
        shape: the object.
    """

    def __init__(self, shape: SynthShape) -> None:
        self.shape = shape
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self._scene, vertices=shape.vertices.astype(np.float32), indices=shape.faces.astype(np.int32))
        mats = shape.materials
        self._albedo = np.array([m.albedo for m in mats])[shape.face_part]
        self._spec = np.array([m.specular for m in mats])[shape.face_part]
        self._shin = np.array([m.shininess for m in mats])[shape.face_part]

    def _trace(self, K: np.ndarray, T: np.ndarray, uv: np.ndarray, lighting: Lighting) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast rays through pixel coordinates ``uv`` (N, 2).

        Returns:
            ``(face, rgb, hit)``: (N,) hit face index or -1, (N, 3) linear radiance (0 where
            missed) and the (N,) boolean hit mask.
        """
        R, t = T[:3, :3], T[:3, 3]
        origin = -R.T @ t
        rays_cam = np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ np.linalg.inv(K).T
        dirs = rays_cam @ R  # rotate camera-frame directions into the object frame: R^T d
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        origins = np.broadcast_to(origin, dirs.shape).astype(np.float32)
        res = self._scene.run(origins, dirs.astype(np.float32), output=1)
        face = res["primID"].astype(np.int64)
        ray = np.nonzero(face >= 0)[0]
        rgb = np.zeros((len(uv), 3))
        if len(ray):
            tri = face[ray]
            u, v = res["u"][ray].astype(np.float64), res["v"][ray].astype(np.float64)
            vn = self.shape.vertex_normals[self.shape.faces[tri]]  # (M, 3 corners, 3)
            n = (1 - u - v)[:, None] * vn[:, 0] + u[:, None] * vn[:, 1] + v[:, None] * vn[:, 2]
            n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
            view = -dirs[ray]
            n = np.where((np.einsum("ij,ij->i", n, view) < 0)[:, None], -n, n)  # face the viewer
            rgb[ray] = shade(n, view, self._albedo[tri], self._spec[tri], self._shin[tri], lighting)
        return face, rgb, face >= 0

    def render(self, K: np.ndarray, T_cam_obj: np.ndarray, width: int, height: int, lighting: Lighting,
               roi: tuple[int, int, int, int] | None = None, antialias: bool = True) -> RenderResult:
        """Render the object.

        Args:
            K: (3, 3) intrinsics of the image.
            T_cam_obj: (4, 4) object-to-camera pose.
            width: image width.
            height: image height.
            lighting: the lights (object frame).
            roi: optional ``(x0, y0, x1, y1)`` pixel rectangle outside which no ray is cast (the
                object must project inside it).
            antialias: supersample silhouette and part-boundary pixels 2x2.

        Returns:
            The rendered object.
        """
        x0, y0, x1, y1 = roi if roi is not None else (0, 0, width, height)
        x0, y0 = min(max(0, x0), width), min(max(0, y0), height)
        x1, y1 = max(min(width, x1), x0), max(min(height, y1), y0)
        h, w = y1 - y0, x1 - x0
        ys, xs = np.mgrid[y0:y1, x0:x1]
        uv = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], axis=1)
        face, rgb, hit = self._trace(K, T_cam_obj, uv, lighting)
        color = rgb.reshape(h, w, 3)
        hit = hit.reshape(h, w)
        coverage = hit.astype(np.float64)
        part = np.where(face >= 0, self.shape.face_part[np.maximum(face, 0)], -1).reshape(h, w)
        if antialias and h and w:
            self._antialias(K, T_cam_obj, lighting, part, (x0, y0), color, coverage)
        return RenderResult((x0, y0, x1, y1), linear_to_srgb(color).astype(np.float32), coverage.astype(np.float32),
                            hit, width, height)

    def _antialias(self, K: np.ndarray, T: np.ndarray, lighting: Lighting, part: np.ndarray,
                   offset: tuple[int, int], color: np.ndarray, coverage: np.ndarray) -> None:
        """Re-render pixels whose 4-neighbourhood changes part (or hit/miss) with 2x2 sub-rays."""
        edge = np.zeros(part.shape, dtype=bool)
        dy = part[1:] != part[:-1]
        dx = part[:, 1:] != part[:, :-1]
        edge[1:] |= dy
        edge[:-1] |= dy
        edge[:, 1:] |= dx
        edge[:, :-1] |= dx
        iy, ix = np.nonzero(edge)
        if not len(iy):
            return
        offsets = np.array([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]])
        uv = (np.stack([ix + offset[0], iy + offset[1]], axis=1)[:, None, :] + offsets[None]).reshape(-1, 2)
        _, rgb, h = self._trace(K, T, uv, lighting)
        rgb = rgb.reshape(-1, 4, 3)
        n_hit = h.reshape(-1, 4).sum(1)
        coverage[iy, ix] = n_hit / 4.0
        # mean colour of the sub-rays that hit (linear radiance; misses contribute zero)
        color[iy, ix] = np.where(n_hit[:, None] > 0, rgb.sum(1) / np.maximum(n_hit, 1)[:, None], 0.0)
