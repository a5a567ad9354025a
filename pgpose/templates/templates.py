"""RGB-D templates of an object: views rendered from its Gaussians, with camera and pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pgpose.errors import RecordError, ShapeError

#: Arrays stored per template in ``templates.npz`` (plus the scalar-ish ``center``/``distance``).
ARRAYS = ("K", "T_cam_obj", "rgb", "alpha", "depth", "normal")


@dataclass
class TemplateSet:
    """T square templates of side S rendered from an object's Gaussians.

    Pixel convention: pixel (row i, col j) has its centre at continuous coordinates
    ``(j + 0.5, i + 0.5)``, the convention in which ``K`` projects points.

    Attributes:
        K: (T, 3, 3) float64 intrinsics of each template.
        T_cam_obj: (T, 4, 4) float64 object-to-camera poses.
        rgb: (T, S, S, 3) uint8 colour on a black background.
        alpha: (T, S, S) float32 rendered opacity in [0, 1].
        depth: (T, S, S) float32 planar z-depth in metres (0 where nothing was rendered).
        normal: (T, S, S, 3) float32 unit camera-frame normals (0 where nothing was rendered).
        center: (3,) float64 object-frame point every template camera looks at.
        distance: camera distance from ``center`` in metres.
    """

    K: np.ndarray
    T_cam_obj: np.ndarray
    rgb: np.ndarray
    alpha: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    center: np.ndarray
    distance: float

    def __post_init__(self) -> None:
        t = self.rgb.shape[0]
        if self.rgb.ndim != 4 or self.rgb.shape[3] != 3 or self.rgb.shape[1] != self.rgb.shape[2]:
            raise ShapeError(f"TemplateSet.rgb: expected (T, S, S, 3), got {self.rgb.shape}")
        s = self.rgb.shape[1]
        want = {"K": (t, 3, 3), "T_cam_obj": (t, 4, 4), "alpha": (t, s, s), "depth": (t, s, s), "normal": (t, s, s, 3)}
        for name, shape in want.items():
            if getattr(self, name).shape != shape:
                raise ShapeError(f"TemplateSet.{name}: expected {shape}, got {getattr(self, name).shape}")
        self.center = np.asarray(self.center, dtype=np.float64).reshape(3)
        self.distance = float(self.distance)

    def __len__(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def size(self) -> int:
        """Side S of the templates in pixels."""
        return int(self.rgb.shape[1])

    @property
    def mask(self) -> np.ndarray:
        """(T, S, S) bool: rendered opacity above 0.5."""
        return self.alpha > 0.5

    def view_dirs(self) -> np.ndarray:
        """(T, 3) unit object-frame directions from :attr:`center` towards each camera."""
        R, t = self.T_cam_obj[:, :3, :3], self.T_cam_obj[:, :3, 3]
        eye = -np.einsum("tji,tj->ti", R, t)  # camera centres: -R^T t
        d = eye - self.center
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def lift(self, index: int, xy: np.ndarray, min_alpha: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
        """Object-frame 3D points of pixels of template ``index`` through its depth.

        The depth of the pixel holding each point (``floor``) is used along the ray through
        the point's exact continuous coordinate: ``p_cam = z K^-1 [x, y, 1]``, then
        ``p_obj = T_cam_obj^-1 p_cam``.

        Args:
            index: template index.
            xy: continuous pixel coordinates in the template.
            min_alpha: points where the rendered opacity is lower are invalid.

        Returns:
            ``(points, valid)``: object-frame points (zero where invalid) and a validity mask.

        Shape:
            xy (M, 2) -> points (M, 3), valid (M,)
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        s = self.size
        col = np.clip(np.floor(xy[:, 0]).astype(np.int64), 0, s - 1)
        row = np.clip(np.floor(xy[:, 1]).astype(np.int64), 0, s - 1)
        z = self.depth[index, row, col].astype(np.float64)
        inside = (xy[:, 0] >= 0) & (xy[:, 0] < s) & (xy[:, 1] >= 0) & (xy[:, 1] < s)
        valid = inside & (z > 0) & (self.alpha[index, row, col] >= min_alpha)
        rays = np.concatenate((xy, np.ones((len(xy), 1))), axis=1) @ np.linalg.inv(self.K[index]).T
        p_cam = rays * z[:, None]
        T = self.T_cam_obj[index]
        p_obj = (p_cam - T[:3, 3]) @ T[:3, :3]
        p_obj[~valid] = 0.0
        return p_obj, valid

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The mapping of arrays stored in ``templates.npz`` (see :meth:`from_arrays`)."""
        out = {k: getattr(self, k) for k in ARRAYS}
        out["alpha"] = self.alpha.astype(np.float16)
        out["normal"] = self.normal.astype(np.float16)
        out["center"] = self.center
        out["distance"] = np.array(self.distance)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], where: str = "templates.npz") -> TemplateSet:
        """Rebuild from :meth:`to_arrays` output.

        Raises:
            RecordError: an array is missing or has the wrong shape.
        """
        missing = [k for k in (*ARRAYS, "center", "distance") if k not in arrays]
        if missing:
            raise RecordError(where, f"templates are missing array(s) {missing}")
        try:
            return cls(
                K=np.asarray(arrays["K"], np.float64),
                T_cam_obj=np.asarray(arrays["T_cam_obj"], np.float64),
                rgb=np.asarray(arrays["rgb"], np.uint8),
                alpha=np.asarray(arrays["alpha"], np.float32),
                depth=np.asarray(arrays["depth"], np.float32),
                normal=np.asarray(arrays["normal"], np.float32),
                center=np.asarray(arrays["center"], np.float64),
                distance=float(arrays["distance"]),
            )
        except ShapeError as e:
            raise RecordError(where, f"malformed templates: {e}") from None
