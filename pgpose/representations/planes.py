"""Local plane detection on a fused object point cloud (the planar priors of PG-Pose / PGSR).

The paper fits planes "on spatially coherent neighbourhoods, [so] the resulting planar regions
are mainly local". :func:`detect_planes` therefore works seed by seed:

1. pick a random seed among the points not yet explained by a plane;
2. run RANSAC for a plane in the seed's k-nearest-neighbour neighbourhood (inliers must be
   within the distance threshold and have a point normal within the angle threshold);
3. grow the region outwards through radius neighbours, admitting points that satisfy the same
   distance and normal tests against the current plane, which is refit (centroid and smallest
   eigenvector of the inliers' covariance) after every growth step;
4. keep the region when it has at least ``min_inliers`` points.

Finally planes with nearly equal normals and offsets are merged and refit. Each plane's normal is
the eigenvector of the smallest eigenvalue of its inliers' covariance (paper), oriented to agree
with its points' normals. Planes are ``n . x + d = 0`` with unit ``n`` and ``d = -n . c``.

With ``offset_quantile`` set, each plane is then moved along its normal to that quantile of its
inliers' signed distances (the centroid moves, the normal and the in-plane extent stay). A
cloud fused from Gaussians that the masks bound lies on the visual hull wherever no reference
silhouette touches a face: there it bulges *outwards* from the true face (a roof over a sloped
face seen from above only), never inwards, while the face's edges, which silhouettes do
carve, lie on it. A low quantile therefore lays the plane through those edges rather than
through the middle of the bulge.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from pgpose.config import cfg_field
from pgpose.errors import ConfigError, RecordError, ShapeError
from pgpose.representations.pointcloud import as_numpy, estimate_normals

PLANES_FORMAT = "pgpose-planes"
PLANES_VERSION = 1


@dataclass
class PlaneDetectionConfig:
    """Settings of :func:`detect_planes`."""

    distance_threshold: float = cfg_field(0.01, "max point-to-plane distance of an inlier, as a fraction of the object diameter")
    normal_threshold_deg: float = cfg_field(20.0, "max angle (degrees) between a point's normal and the plane normal for an inlier")
    neighborhood_size: int = cfg_field(40, "points in a seed's local neighbourhood, where RANSAC fits the first plane")
    ransac_iterations: int = cfg_field(64, "RANSAC plane hypotheses per seed neighbourhood")
    min_inliers: int = cfg_field(50, "smallest planar region kept (points)")
    grow_radius_scale: float = cfg_field(1.5, "region-growing radius as a multiple of the median distance to the 8th neighbour")
    merge_angle_deg: float = cfg_field(5.0, "planes whose normals differ by less than this and whose offsets agree are merged")
    max_planes: int = cfg_field(256, "stop after this many planes")
    max_seed_failures: int = cfg_field(64, "stop after this many consecutive seeds that give no plane")
    normal_k: int = cfg_field(16, "neighbours for PCA point normals when the cloud has none")
    offset_quantile: float | None = cfg_field(
        None, "place each plane at this quantile of its inliers' signed distances along its outward normal instead of "
              "through their centroid (None: through the centroid, the least-squares plane); see detect_planes")
    seed: int = cfg_field(0, "random seed for seeds and RANSAC samples")


def _fit(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centroid, unit normal (smallest eigenvector), in-plane axes (2, 3) and eigenvalues."""
    c = points.mean(axis=0)
    X = points - c
    vals, vecs = np.linalg.eigh(X.T @ X / len(points))
    return c, vecs[:, 0], np.stack([vecs[:, 2], vecs[:, 1]]), vals


@dataclass
class PlaneSet:
    """Detected planes and the labels of the points they were detected on.

    Attributes:
        normals: (P, 3) unit normals.
        centroids: (P, 3) centroids of the inliers.
        counts: (P,) inlier counts.
        axes: (P, 2, 3) in-plane unit axes (largest then second principal direction).
        bounds: (P, 4) ``(u_min, u_max, v_min, v_max)`` of the inliers along ``axes``, relative
            to the centroid: the plane's in-plane extent.
        labels: (N,) plane index per point of the detection cloud, -1 for none (may be empty
            when loaded from JSON without labels).
    """

    normals: np.ndarray
    centroids: np.ndarray
    counts: np.ndarray
    axes: np.ndarray
    bounds: np.ndarray
    labels: np.ndarray

    def __post_init__(self) -> None:
        self.normals = as_numpy(self.normals, "PlaneSet.normals", (None, 3)).reshape(-1, 3)
        p = len(self.normals)
        self.centroids = as_numpy(self.centroids, "PlaneSet.centroids", (p, 3)).reshape(p, 3)
        self.counts = as_numpy(self.counts, "PlaneSet.counts", (p,), np.int64)
        self.axes = as_numpy(self.axes, "PlaneSet.axes", None).reshape(p, 2, 3)
        self.bounds = as_numpy(self.bounds, "PlaneSet.bounds", None).reshape(p, 4)
        self.labels = as_numpy(self.labels, "PlaneSet.labels", (None,), np.int64)

    def __len__(self) -> int:
        return len(self.normals)

    @property
    def offsets(self) -> np.ndarray:
        """(P,) plane offsets ``d`` with ``n . x + d = 0``."""
        return -(self.normals * self.centroids).sum(axis=1)

    def distances(self, points) -> np.ndarray:
        """(M, P) signed point-to-plane distances of ``points`` (M, 3)."""
        X = as_numpy(points, "PlaneSet.distances.points", (None, 3))
        return X @ self.normals.T + self.offsets

    def assign(self, points, max_dist: float, normals=None, max_angle_deg: float = 30.0, margin: float | None = None,
               chunk: int = 8192) -> np.ndarray:
        """Label points (e.g. Gaussian means) with their nearest plane.

        A point may take plane ``p`` when it lies within ``max_dist`` of the plane, its
        projection falls inside the plane's in-plane extent grown by ``margin`` and, when
        ``normals`` are given, its normal is within ``max_angle_deg`` of ``±n_p``. Among the
        admissible planes the one at the smallest distance wins.

        Args:
            points: query points.
            max_dist: distance threshold in metres.
            normals: unit normals of the points (sign ignored), or None.
            max_angle_deg: normal threshold in degrees.
            margin: extent margin in metres; ``max_dist`` when None.
            chunk: points processed at a time (memory bound).

        Returns:
            (M,) int64 plane index per point, -1 for none.

        Shape:
            - points: (M, 3)
            - normals: (M, 3)
        """
        X = as_numpy(points, "PlaneSet.assign.points", (None, 3))
        N = None if normals is None else as_numpy(normals, "PlaneSet.assign.normals", X.shape)
        out = np.full(len(X), -1, dtype=np.int64)
        if len(self) == 0 or len(X) == 0:
            return out
        margin = max_dist if margin is None else margin
        cos_t = np.cos(np.deg2rad(max_angle_deg))
        for s in range(0, len(X), chunk):
            x = X[s : s + chunk]
            rel = x[:, None, :] - self.centroids[None]  # (m, P, 3)
            dist = np.abs(np.einsum("mpi,pi->mp", rel, self.normals))
            uv = np.einsum("mpi,pki->mpk", rel, self.axes)  # (m, P, 2)
            ok = (dist <= max_dist) & (uv[..., 0] >= self.bounds[:, 0] - margin) & (uv[..., 0] <= self.bounds[:, 1] + margin)
            ok &= (uv[..., 1] >= self.bounds[:, 2] - margin) & (uv[..., 1] <= self.bounds[:, 3] + margin)
            if N is not None:
                ok &= np.abs(N[s : s + chunk] @ self.normals.T) >= cos_t
            dist = np.where(ok, dist, np.inf)
            best = dist.argmin(axis=1)
            out[s : s + chunk] = np.where(np.isfinite(dist[np.arange(len(x)), best]), best, -1)
        return out

    # -- serialisation ----------------------------------------------------------------------
    def to_dict(self, include_labels: bool = True) -> dict:
        """JSON-friendly dict (the ``planes.json`` layout)."""
        planes = [
            {
                "normal": self.normals[i].tolist(),
                "centroid": self.centroids[i].tolist(),
                "offset": float(self.offsets[i]),
                "count": int(self.counts[i]),
                "axes": self.axes[i].tolist(),
                "bounds": self.bounds[i].tolist(),
            }
            for i in range(len(self))
        ]
        out = {"format": PLANES_FORMAT, "version": PLANES_VERSION, "planes": planes}
        if include_labels:
            out["labels"] = self.labels.tolist()
        return out

    def to_json(self, include_labels: bool = True) -> str:
        """The ``planes.json`` text (see :meth:`to_dict`)."""
        return json.dumps(self.to_dict(include_labels))

    @classmethod
    def from_json(cls, text: str, path: str | Path = "planes.json") -> PlaneSet:
        """Parse :meth:`to_json` output.

        Raises:
            RecordError: not JSON, another format, a newer version or missing keys (``path`` is
                used in the message).
        """
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise RecordError(path, f"planes file is not valid JSON ({e})") from None
        if not isinstance(data, dict) or data.get("format") != PLANES_FORMAT:
            raise RecordError(path, f"not a planes file (expected format {PLANES_FORMAT!r})")
        if int(data.get("version", 0)) > PLANES_VERSION:
            raise RecordError(path, f"planes format {data['version']} is newer than this pgpose supports ({PLANES_VERSION})")
        try:
            planes = data["planes"]
            return cls(
                normals=np.array([p["normal"] for p in planes], dtype=np.float64).reshape(-1, 3),
                centroids=np.array([p["centroid"] for p in planes], dtype=np.float64).reshape(-1, 3),
                counts=np.array([p["count"] for p in planes], dtype=np.int64),
                axes=np.array([p["axes"] for p in planes], dtype=np.float64).reshape(-1, 2, 3),
                bounds=np.array([p["bounds"] for p in planes], dtype=np.float64).reshape(-1, 4),
                labels=np.array(data.get("labels", []), dtype=np.int64),
            )
        except (KeyError, TypeError, ValueError, ShapeError) as e:
            raise RecordError(path, f"malformed planes file: {type(e).__name__}: {e}") from None

    def save(self, path: str | Path, include_labels: bool = True) -> Path:
        """Write :meth:`to_json` to ``path``."""
        path = Path(path)
        path.write_text(self.to_json(include_labels))
        return path

    @classmethod
    def load(cls, path: str | Path) -> PlaneSet:
        """Read a ``planes.json`` file.

        Raises:
            RecordError: missing or malformed file.
        """
        path = Path(path)
        if not path.is_file():
            raise RecordError(path, "planes file not found")
        return cls.from_json(path.read_text(), path)


@dataclass
class PlaneChange:
    """How much a plane set changed between two iterations (inlier-weighted).

    Attributes:
        mean_angle_deg: mean angle between matched planes.
        mean_offset: mean distance between matched planes (centroid to the other plane), metres.
        unmatched: fraction of inliers, over both sets, on planes without a match.
    """

    mean_angle_deg: float
    mean_offset: float
    unmatched: float

    def converged(self, angle_deg: float = 2.0, offset: float = float("inf"), unmatched: float = 0.1) -> bool:
        """Whether every measure is below its tolerance."""
        return self.mean_angle_deg <= angle_deg and self.mean_offset <= offset and self.unmatched <= unmatched


def plane_change(a: PlaneSet, b: PlaneSet, max_dist: float, max_angle_deg: float = 10.0) -> PlaneChange:
    """Compare two plane sets, e.g. to "iterate until the planes stop changing".

    Each plane is matched to the plane of the other set with the smallest normal angle among
    those within ``max_dist`` of its centroid; a match needs an angle below ``max_angle_deg``.
    The measures are symmetric in ``a`` and ``b``.

    Returns:
        The :class:`PlaneChange`; identical sets give zeros, two empty sets too.
    """
    angles, offsets, weights, unmatched = [], [], [], 0.0
    total = float(a.counts.sum() + b.counts.sum())
    for src, dst in ((a, b), (b, a)):
        if len(src) == 0:
            continue
        if len(dst) == 0:
            unmatched += float(src.counts.sum())
            continue
        cos = np.clip(np.abs(src.normals @ dst.normals.T), 0.0, 1.0)  # (Ps, Pd)
        ang = np.degrees(np.arccos(cos))
        off = np.abs(dst.distances(src.centroids))  # (Ps, Pd)
        ang = np.where(off <= max_dist, ang, np.inf)
        j = ang.argmin(axis=1)
        best = ang[np.arange(len(src)), j]
        ok = best <= max_angle_deg
        unmatched += float(src.counts[~ok].sum())
        angles.append(best[ok])
        offsets.append(off[np.arange(len(src)), j][ok])
        weights.append(src.counts[ok].astype(np.float64))
    if total == 0:
        return PlaneChange(0.0, 0.0, 0.0)
    w = np.concatenate(weights) if weights else np.zeros(0)
    if w.sum() == 0:
        return PlaneChange(float("inf"), float("inf"), unmatched / total)
    return PlaneChange(
        float(np.average(np.concatenate(angles), weights=w)),
        float(np.average(np.concatenate(offsets), weights=w)),
        unmatched / total,
    )


class _Accumulator:
    """Running sums of a growing region, so the plane can be refit in O(1)."""

    def __init__(self, X: np.ndarray) -> None:
        self.n = len(X)
        self.s1 = X.sum(axis=0)
        self.s2 = X.T @ X

    def add(self, X: np.ndarray) -> None:
        self.n += len(X)
        self.s1 += X.sum(axis=0)
        self.s2 += X.T @ X

    def plane(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.s1 / self.n
        _, vecs = np.linalg.eigh(self.s2 / self.n - np.outer(c, c))
        return c, vecs[:, 0]


def detect_planes(points, normals=None, cfg: PlaneDetectionConfig | None = None, diameter: float | None = None) -> PlaneSet:
    """Detect local planar regions in a point cloud (see the module docstring).

    Args:
        points: the fused cloud (object frame, metres).
        normals: unit point normals; estimated by PCA when None (oriented away from the centroid).
        cfg: detection settings; defaults when None.
        diameter: object diameter in metres for the distance threshold; the diagonal of the
            cloud's bounding box when None.

    Returns:
        The :class:`PlaneSet`, deterministic for ``cfg.seed``; planes sorted by decreasing
        inlier count.

    Shape:
        - points: (N, 3)
        - normals: (N, 3)
    """
    cfg = cfg or PlaneDetectionConfig()
    if cfg.offset_quantile is not None and not 0.0 <= cfg.offset_quantile <= 1.0:
        raise ConfigError(f"detect_planes: offset_quantile must be in [0, 1] or None, got {cfg.offset_quantile}")
    P = as_numpy(points, "detect_planes.points", (None, 3))
    n = len(P)
    empty = PlaneSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 2, 3)), np.zeros((0, 4)), np.full(n, -1))
    if n < max(3, cfg.min_inliers):
        return empty
    origin = P.mean(axis=0)
    X = P - origin  # centred for well-conditioned running covariances
    Nrm = estimate_normals(P, cfg.normal_k) if normals is None else as_numpy(normals, "detect_planes.normals", (n, 3))
    Nrm = Nrm / np.maximum(np.linalg.norm(Nrm, axis=1, keepdims=True), 1e-12)
    if diameter is None:
        diameter = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))
    thr = cfg.distance_threshold * diameter
    cos_t = np.cos(np.deg2rad(cfg.normal_threshold_deg))
    rng = np.random.default_rng(cfg.seed)
    tree = cKDTree(X)
    sub = rng.choice(n, size=min(n, 2000), replace=False)
    spacing = float(np.median(tree.query(X[sub], k=min(9, n))[0][:, -1]))
    radius = cfg.grow_radius_scale * spacing
    k_nb = min(cfg.neighborhood_size, n)

    labels = np.full(n, -1, dtype=np.int64)
    tried = np.zeros(n, dtype=bool)
    failures = 0
    n_planes = 0
    while n_planes < cfg.max_planes and failures < cfg.max_seed_failures:
        cand = np.flatnonzero((labels < 0) & ~tried)
        if len(cand) < cfg.min_inliers:
            break
        s = int(cand[rng.integers(len(cand))])
        nb = tree.query(X[s], k=k_nb)[1]
        nb = nb[labels[nb] < 0]
        region = _ransac(X[nb], Nrm[nb], thr, cos_t, cfg.ransac_iterations, rng)
        if region is None:
            tried[s] = True
            failures += 1
            continue
        members = _grow(nb[region], X, Nrm, labels, tree, radius, thr, cos_t)
        if len(members) < cfg.min_inliers:
            tried[nb] = True
            tried[s] = True
            failures += 1
            continue
        labels[members] = n_planes
        n_planes += 1
        failures = 0
    labels = _merge(X, labels, n_planes, thr, np.cos(np.deg2rad(cfg.merge_angle_deg)))
    return _build(X, Nrm, labels, origin, cfg.offset_quantile)


def _ransac(X: np.ndarray, N: np.ndarray, thr: float, cos_t: float, iters: int, rng: np.random.Generator) -> np.ndarray | None:
    """Indices (into ``X``) of the best RANSAC plane's inliers, or None."""
    m = len(X)
    if m < 3:
        return None
    tri = np.stack([rng.choice(m, size=3, replace=False) for _ in range(iters)])
    a, b, c = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
    nrm = np.cross(b - a, c - a)
    norm = np.linalg.norm(nrm, axis=1)
    good = norm > 1e-12
    if not good.any():
        return None
    nrm = nrm[good] / norm[good, None]
    a = a[good]
    dist = np.abs((X[None] - a[:, None]) @ nrm[..., None])[..., 0]  # (h, m)
    inl = (dist <= thr) & (np.abs(N @ nrm.T).T >= cos_t)
    best = int(inl.sum(axis=1).argmax())
    idx = np.flatnonzero(inl[best])
    return idx if len(idx) >= 3 else None


def _grow(seed_idx: np.ndarray, X: np.ndarray, N: np.ndarray, labels: np.ndarray, tree: cKDTree,
          radius: float, thr: float, cos_t: float) -> np.ndarray:
    """Grow a region from ``seed_idx`` through radius neighbours; returns its point indices."""
    acc = _Accumulator(X[seed_idx])
    c, nrm = acc.plane()
    in_region = np.zeros(len(X), dtype=bool)
    in_region[seed_idx] = True
    frontier = seed_idx
    while len(frontier):
        nbrs = tree.query_ball_point(X[frontier], radius)
        cand = np.unique(np.fromiter(itertools.chain.from_iterable(nbrs), dtype=np.int64))
        cand = cand[~in_region[cand] & (labels[cand] < 0)]
        ok = (np.abs((X[cand] - c) @ nrm) <= thr) & (np.abs(N[cand] @ nrm) >= cos_t)
        frontier = cand[ok]
        if len(frontier):
            in_region[frontier] = True
            acc.add(X[frontier])
            c, nrm = acc.plane()
    return np.flatnonzero(in_region)


def _merge(X: np.ndarray, labels: np.ndarray, p: int, thr: float, cos_merge: float) -> np.ndarray:
    """Union planes with near-equal normals whose centroids lie on each other's plane."""
    if p < 2:
        return labels
    fits = [_fit(X[labels == i]) for i in range(p)]
    C = np.stack([f[0] for f in fits])
    Nn = np.stack([f[1] for f in fits])
    close = np.abs(Nn @ Nn.T) >= cos_merge
    d_ij = np.abs(((C[None, :, :] - C[:, None, :]) * Nn[:, None, :]).sum(-1))  # centroid j to plane i
    close &= (d_ij <= thr) & (d_ij.T <= thr)
    parent = np.arange(p)

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in np.argwhere(np.triu(close, 1)):
        ri, rj = root(i), root(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([root(i) for i in range(p)])
    out = labels.copy()
    has = labels >= 0
    out[has] = roots[labels[has]]
    return out


def _build(X: np.ndarray, N: np.ndarray, labels: np.ndarray, origin: np.ndarray,
           offset_quantile: float | None = None) -> PlaneSet:
    """Refit every plane from its inliers and relabel planes by decreasing size; with
    ``offset_quantile``, move each along its normal to that quantile of its inliers' signed
    distances."""
    ids, counts = np.unique(labels[labels >= 0], return_counts=True)
    order = ids[np.argsort(-counts, kind="stable")]
    remap = np.full(labels.max() + 2 if len(labels) else 1, -1, dtype=np.int64)
    remap[order] = np.arange(len(order))
    new_labels = np.where(labels >= 0, remap[labels], -1)
    normals, centroids, axes, bounds, cnt = [], [], [], [], []
    for i in range(len(order)):
        pts = X[new_labels == i]
        c, nrm, ax, _ = _fit(pts)
        if (N[new_labels == i] @ nrm).sum() < 0:
            nrm = -nrm
        if offset_quantile is not None:
            c = c + nrm * float(np.quantile((pts - c) @ nrm, offset_quantile))
        uv = (pts - c) @ ax.T
        normals.append(nrm)
        centroids.append(c + origin)
        axes.append(ax)
        bounds.append([uv[:, 0].min(), uv[:, 0].max(), uv[:, 1].min(), uv[:, 1].max()])
        cnt.append(len(pts))
    p = len(order)
    return PlaneSet(
        np.array(normals).reshape(p, 3), np.array(centroids).reshape(p, 3), np.array(cnt, dtype=np.int64),
        np.array(axes).reshape(p, 2, 3), np.array(bounds).reshape(p, 4), new_labels,
    )
