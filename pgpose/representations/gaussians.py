"""A container of raw, trainable 3D Gaussian parameters (3DGS / planar GS).

The parameters are stored *before* their activations, as in 3DGS:

* ``means`` (N, 3): centres in the object frame, metres.
* ``quats`` (N, 4): rotations as unnormalised quaternions ``(w, x, y, z)``.
* ``log_scales`` (N, 3): log of the per-axis standard deviations.
* ``opacity_logits`` (N,): logit of the opacity.
* ``sh`` (N, (d+1)^2, 3): spherical-harmonics coefficients per colour channel; ``sh[:, 0]``
  is the DC term (see :func:`rgb_to_sh0`).

The activated values are :attr:`GaussianModel.scales` (``exp``), :attr:`GaussianModel.opacities`
(``sigmoid``) and :attr:`GaussianModel.unit_quats` (normalised). The *normal* of a Gaussian is
its shortest axis (the column of its rotation matrix whose scale is smallest), the convention of
planar Gaussian splatting (PGSR).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import torch

from pgpose.errors import ShapeError

#: The zeroth-order real spherical harmonic, 1 / (2 sqrt(pi)).
SH_C0 = 0.28209479177387814


def rgb_to_sh0(rgb: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """DC spherical-harmonics coefficient whose rendered colour is ``rgb``.

    Args:
        rgb: colours in [0, 1].

    Returns:
        ``(rgb - 0.5) / C0``, same type and shape as the input.

    Shape:
        - rgb: (..., 3)
        - output: (..., 3)
    """
    return (rgb - 0.5) / SH_C0


def sh0_to_rgb(sh0: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Colour of a DC spherical-harmonics coefficient (inverse of :func:`rgb_to_sh0`).

    Shape:
        - sh0: (..., 3)
        - output: (..., 3)
    """
    return sh0 * SH_C0 + 0.5


def quat_to_rotmat(quats: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of (not necessarily unit) quaternions ``(w, x, y, z)``.

    Shape:
        - quats: (N, 4)
        - output: (N, 3, 3)
    """
    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]
    return torch.stack(rows, dim=-1).reshape(*q.shape[:-1], 3, 3)


def quat_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``a * b`` of quaternions ``(w, x, y, z)``; ``R(a*b) = R(a) R(b)``.

    Shape:
        - a, b: (N, 4)
        - output: (N, 4)
    """
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def _as_tensor(x: torch.Tensor | np.ndarray, name: str, shape: tuple[int | None, ...]) -> torch.Tensor:
    t = torch.as_tensor(x)
    if t.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, t.shape, strict=True)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ShapeError(f"GaussianModel.{name}: expected shape {want}, got {tuple(t.shape)}")
    return t


@dataclass
class GaussianModel:
    """Raw trainable parameters of N 3D Gaussians (see the module docstring).

    Attributes:
        means: (N, 3) centres.
        quats: (N, 4) unnormalised quaternions ``(w, x, y, z)``.
        log_scales: (N, 3) log standard deviations.
        opacity_logits: (N,) opacity logits.
        sh: (N, (d+1)^2, 3) spherical-harmonics coefficients.

    Raises:
        ShapeError: inconsistent shapes or an SH count that is not a square.
    """

    means: torch.Tensor
    quats: torch.Tensor
    log_scales: torch.Tensor
    opacity_logits: torch.Tensor
    sh: torch.Tensor

    def __post_init__(self) -> None:
        self.means = _as_tensor(self.means, "means", (None, 3))
        n = self.means.shape[0]
        self.quats = _as_tensor(self.quats, "quats", (n, 4))
        self.log_scales = _as_tensor(self.log_scales, "log_scales", (n, 3))
        self.opacity_logits = _as_tensor(self.opacity_logits, "opacity_logits", (n,))
        self.sh = _as_tensor(self.sh, "sh", (n, None, 3))
        k = self.sh.shape[1]
        if k < 1 or math.isqrt(k) ** 2 != k:
            raise ShapeError(f"GaussianModel.sh: expected (d+1)^2 coefficients per channel, got {k}")

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def from_points(
        cls,
        points: torch.Tensor | np.ndarray,
        colors: torch.Tensor | np.ndarray | None = None,
        *,
        sh_degree: int = 3,
        opacity: float = 0.1,
        knn: int = 3,
        min_scale: float = 1e-7,
    ) -> GaussianModel:
        """Initialise isotropic Gaussians on points, sized by their neighbours (as 3DGS does).

        Each scale is the root of the mean squared distance to the ``knn`` nearest other points;
        rotations are the identity, the opacity is ``opacity`` and the colour sets the SH DC term
        (higher bands start at zero).

        Args:
            points: centres.
            colors: RGB in [0, 1]; grey (0.5) when None.
            sh_degree: SH degree d (0..3 in common viewers).
            opacity: initial opacity in (0, 1).
            knn: neighbours used for the scale.
            min_scale: lower bound of the scale (duplicate points).

        Returns:
            A float32 model on the CPU.

        Shape:
            - points: (N, 3)
            - colors: (N, 3)
        """
        from scipy.spatial import cKDTree

        pts = np.asarray(torch.as_tensor(points).detach().cpu(), dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
            raise ShapeError(f"GaussianModel.from_points: expected (N, 3) points with N > 0, got {pts.shape}")
        if not 0.0 < opacity < 1.0:
            raise ShapeError(f"GaussianModel.from_points: opacity must be in (0, 1), got {opacity}")
        n = len(pts)
        if n > 1:
            k = min(knn, n - 1)
            dist, _ = cKDTree(pts).query(pts, k=k + 1)
            dist = dist[:, 1:].reshape(n, k)
            scale = np.sqrt(np.mean(dist**2, axis=1))
        else:
            scale = np.ones(1)
        scale = np.maximum(scale, min_scale)
        if colors is None:
            rgb = torch.full((n, 3), 0.5)
        else:
            rgb = _as_tensor(torch.as_tensor(colors).detach().cpu(), "colors", (n, 3)).float()
        sh = torch.zeros(n, (sh_degree + 1) ** 2, 3)
        sh[:, 0] = rgb_to_sh0(rgb)
        quats = torch.zeros(n, 4)
        quats[:, 0] = 1.0
        return cls(
            means=torch.as_tensor(pts, dtype=torch.float32),
            quats=quats,
            log_scales=torch.as_tensor(np.log(scale), dtype=torch.float32)[:, None].repeat(1, 3),
            opacity_logits=torch.full((n,), math.log(opacity / (1.0 - opacity))),
            sh=sh,
        )

    # -- basic properties -------------------------------------------------------------------
    @property
    def num(self) -> int:
        """Number of Gaussians N."""
        return self.means.shape[0]

    def __len__(self) -> int:
        return self.num

    @property
    def sh_degree(self) -> int:
        """SH degree d, from the (d+1)^2 coefficients."""
        return math.isqrt(self.sh.shape[1]) - 1

    @property
    def device(self) -> torch.device:
        """Device of the parameters."""
        return self.means.device

    def tensors(self) -> dict[str, torch.Tensor]:
        """The raw parameters by field name (e.g. to build optimiser groups)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    # -- activations ------------------------------------------------------------------------
    @property
    def scales(self) -> torch.Tensor:
        """(N, 3) standard deviations, ``exp(log_scales)``."""
        return self.log_scales.exp()

    @property
    def opacities(self) -> torch.Tensor:
        """(N,) opacities, ``sigmoid(opacity_logits)``."""
        return torch.sigmoid(self.opacity_logits)

    @property
    def unit_quats(self) -> torch.Tensor:
        """(N, 4) normalised quaternions ``(w, x, y, z)``."""
        return self.quats / self.quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    @property
    def colors(self) -> torch.Tensor:
        """(N, 3) view-independent colour from the SH DC term (not clamped)."""
        return sh0_to_rgb(self.sh[:, 0])

    def rotations(self) -> torch.Tensor:
        """(N, 3, 3) rotation matrices; column j is the direction of axis j (differentiable)."""
        return quat_to_rotmat(self.quats)

    def shortest_axis(self) -> torch.Tensor:
        """(N,) int64 index of the smallest scale of each Gaussian."""
        return self.log_scales.argmin(dim=1)

    def normals(self) -> torch.Tensor:
        """(N, 3) unit normals: the shortest axis of each Gaussian, in the object frame.

        Differentiable w.r.t. ``quats`` (the axis choice itself is discrete). The sign is that of
        the rotation's column; renderers flip it towards the camera.
        """
        R = self.rotations()
        idx = self.shortest_axis()[:, None, None].expand(-1, 3, 1)
        return torch.gather(R, 2, idx).squeeze(2)

    def covariances(self) -> torch.Tensor:
        """(N, 3, 3) covariances ``R diag(s)^2 R^T``."""
        R = self.rotations()
        M = R * self.scales[:, None, :]
        return M @ M.transpose(1, 2)

    # -- copies and subsets -----------------------------------------------------------------
    def _map(self, fn) -> GaussianModel:
        return GaussianModel(**{k: fn(v) for k, v in self.tensors().items()})

    def to(self, device: torch.device | str, dtype: torch.dtype | None = None) -> GaussianModel:
        """A copy on ``device`` (and floating ``dtype`` when given)."""
        return self._map(lambda t: t.to(device=device, dtype=dtype))

    def clone(self) -> GaussianModel:
        """A deep copy (autograd history kept, as ``Tensor.clone``)."""
        return self._map(torch.clone)

    def detach(self) -> GaussianModel:
        """A copy of the tensors detached from autograd (shares storage)."""
        return self._map(torch.Tensor.detach)

    def requires_grad_(self, flag: bool = True) -> GaussianModel:
        """Set ``requires_grad`` on every parameter in place; returns self."""
        for t in self.tensors().values():
            t.requires_grad_(flag)
        return self

    def select(self, index: torch.Tensor | np.ndarray) -> GaussianModel:
        """The Gaussians picked by a boolean mask (N,) or an integer index (M,).

        Raises:
            ShapeError: a boolean mask whose length is not N.
        """
        idx = torch.as_tensor(index, device=self.device)
        if idx.dtype == torch.bool and idx.shape != (self.num,):
            raise ShapeError(f"GaussianModel.select: mask must have shape ({self.num},), got {tuple(idx.shape)}")
        return self._map(lambda t: t[idx])

    index = select

    @staticmethod
    def cat(models: list[GaussianModel]) -> GaussianModel:
        """Concatenate models with the same SH degree.

        Raises:
            ShapeError: empty list or different SH degrees.
        """
        if not models:
            raise ShapeError("GaussianModel.cat: need at least one model")
        degrees = {m.sh_degree for m in models}
        if len(degrees) != 1:
            raise ShapeError(f"GaussianModel.cat: models have different SH degrees {sorted(degrees)}")
        names = models[0].tensors().keys()
        return GaussianModel(**{k: torch.cat([getattr(m, k) for m in models], dim=0) for k in names})

    # -- planar-GS operations ---------------------------------------------------------------
    def _mask(self, mask: torch.Tensor | np.ndarray, where: str) -> torch.Tensor:
        m = torch.as_tensor(mask, device=self.device)
        if m.dtype != torch.bool or m.shape != (self.num,):
            raise ShapeError(f"GaussianModel.{where}: mask must be a ({self.num},) bool array, got {m.dtype} {tuple(m.shape)}")
        return m

    @torch.no_grad()
    def flatten_(self, min_scale: float = 1e-6, mask: torch.Tensor | np.ndarray | None = None) -> GaussianModel:
        """Flatten Gaussians into discs: set the smallest scale to ``min_scale`` (in place).

        Args:
            min_scale: the new standard deviation of the shortest axis (metres).
            mask: (N,) bool, the Gaussians to flatten; all when None.

        Returns:
            self.
        """
        if mask is None:
            rows = torch.arange(self.num, device=self.device)
        else:
            rows = torch.nonzero(self._mask(mask, "flatten_")).squeeze(1)
        cols = self.shortest_axis()[rows]
        self.log_scales[rows, cols] = math.log(min_scale)
        return self

    @torch.no_grad()
    def align_normals_(self, normals: torch.Tensor | np.ndarray, mask: torch.Tensor | np.ndarray | None = None) -> GaussianModel:
        """Rotate each Gaussian minimally so that its shortest axis is parallel to a target normal.

        The applied rotation is the smallest one that takes the current shortest axis ``a`` onto
        ``+n`` or ``-n`` (whichever is closer, so the angle is at most 90 degrees): the axis of
        rotation is ``a x n``, which keeps the in-plane orientation as close as possible to the
        current one. Quaternions are updated in place and left normalised.

        Args:
            normals: target unit normals (normalised here).
            mask: (N,) bool, the Gaussians to rotate (e.g. those assigned to a plane); all when None.

        Returns:
            self.

        Shape:
            - normals: (N, 3)
        """
        n = _as_tensor(normals, "align_normals_.normals", (self.num, 3)).to(self.quats)
        n = n / n.norm(dim=1, keepdim=True).clamp_min(1e-12)
        a = self.normals()
        sign = torch.where((a * n).sum(1, keepdim=True) < 0, -1.0, 1.0).to(n)
        n = n * sign
        # Unit quaternion of the rotation a -> n: (1 + a.n, a x n), normalised; 1 + a.n >= 1.
        q_rot = torch.cat([1.0 + (a * n).sum(1, keepdim=True), torch.linalg.cross(a, n)], dim=1)
        q_rot = q_rot / q_rot.norm(dim=1, keepdim=True)
        new = quat_multiply(q_rot, self.unit_quats)
        if mask is None:
            self.quats.copy_(new)
        else:
            m = self._mask(mask, "align_normals_")
            self.quats[m] = new[m]
        return self
