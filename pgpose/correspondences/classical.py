"""Classical correspondence sources: keypoints on the RGB-D templates, lifted to 3D, FLANN-matched.

Offline (lazily, at :meth:`TemplateCorrespondences.attach`, cached under ``<record>/cache/``):
keypoints and descriptors are extracted on the rendered RGB of every template inside its
rendered mask and lifted to object-frame 3D points through the template's planar depth and pose
(:meth:`pgpose.templates.TemplateSet.lift`). Online: the query crop's keypoints are matched
against the descriptors of *all* templates with FLANN.

Matching all templates (instead of the best-k retrieved ones) needs no retrieval step, but
neighbouring templates see the same surface point, so the plain Lowe ratio test would reject
most good matches (the two nearest descriptors are the same 3D point seen twice). The ratio is
therefore taken against the nearest descriptor whose 3D point lies farther than
``ratio_radius * diameter`` from the best one (a 3D-aware ratio test); when all ``neighbours``
candidates are the same point the match is unambiguous and kept.

Registered sources: ``sift``, ``orb``, ``akaze``, ``superpoint`` (the last needs a local weights
file: ``feature={"weights": "/path/superpoint_v1.pth"}``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pgpose import config as _config
from pgpose import registry
from pgpose.config import cfg_field
from pgpose.correspondences.base import Correspondences
from pgpose.errors import PgposeError, ShapeError
from pgpose.features.base import check_image, check_mask
from pgpose.features.matching import knn_descriptors
from pgpose.templates import load_templates
from pgpose.templates.cache import cache_path, load_cached, save_cached


@dataclass
class ClassicalConfig:
    """Configuration of the template-matching correspondence sources."""

    feature: dict[str, Any] = cfg_field({}, "config of the feature extractor, e.g. {\"max_keypoints\": 1024}")
    ratio: float = cfg_field(0.85, "Lowe ratio threshold (against the nearest descriptor of a different 3D point)")
    ratio_radius: float = cfg_field(0.05, "3D points closer than this fraction of the diameter count as the same point")
    neighbours: int = cfg_field(8, "nearest template descriptors examined per query keypoint")
    min_alpha: float = cfg_field(0.9, "template keypoints where the rendered opacity is lower are dropped")
    template_keypoints: int = cfg_field(400, "keep at most this many keypoints per template, strongest first")
    seed: int = cfg_field(0, "seed of the FLANN index")


class TemplateCorrespondences:
    """2D-3D correspondences by matching query keypoints to lifted template keypoints.

    Subclasses set :attr:`feature_name` (the registered ``feature`` extractor).

    Args:
        cfg: matching settings.
    """

    feature_name: str = ""

    def __init__(self, cfg: ClassicalConfig | None = None) -> None:
        self.cfg = cfg or ClassicalConfig()
        self.extractor = registry.build("feature", self.feature_name, self.cfg.feature)
        self._xy: np.ndarray | None = None
        self._desc: np.ndarray | None = None
        self._pts3d: np.ndarray | None = None
        self._tidx: np.ndarray | None = None
        self._radius = 0.0

    def attach(self, record: Any) -> None:
        """Load (or compute and cache) the lifted template keypoints of ``record``."""
        tpl = load_templates(record)
        payload = {
            "feature": self.feature_name,
            "feature_cfg": _config.to_dict(self.extractor.cfg) if hasattr(self.extractor, "cfg") else {},
            "min_alpha": self.cfg.min_alpha,
            "keypoints": self.cfg.template_keypoints,
            "templates": record.meta.checksums.get("templates.npz") or record.meta.checksums.get("gaussians.ply"),
            "n": len(tpl),
        }
        path = cache_path(record, f"corr-{self.feature_name}", payload)
        data = load_cached(path)
        if data is None:
            data = self._describe_templates(tpl)
            save_cached(path, data)
        self._xy, self._desc, self._pts3d, self._tidx = data["xy"], data["desc"], data["pts3d"], data["template"]
        self._radius = self.cfg.ratio_radius * float(record.meta.diameter)

    def _describe_templates(self, tpl: Any) -> dict[str, np.ndarray]:
        xy, desc, pts, tidx = [], [], [], []
        for i in range(len(tpl)):
            kp = self.extractor.extract(tpl.rgb[i], tpl.alpha[i] >= self.cfg.min_alpha)
            if self.cfg.template_keypoints > 0:
                kp = kp.subset(np.arange(min(len(kp), self.cfg.template_keypoints)))
            p, ok = tpl.lift(i, kp.xy, self.cfg.min_alpha)
            xy.append(kp.xy[ok])
            desc.append(kp.desc[ok])
            pts.append(p[ok])
            tidx.append(np.full(int(ok.sum()), i, dtype=np.int32))
        return {
            "xy": np.concatenate(xy).astype(np.float32),
            "desc": np.concatenate(desc),
            "pts3d": np.concatenate(pts),
            "template": np.concatenate(tidx),
        }

    def correspond(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> Correspondences:
        """Match the keypoints of a query crop to the templates.

        Args:
            image: (H, W, 3) uint8 RGB query crop.
            K: (3, 3) intrinsics of the crop (unused: matching is appearance only).
            mask: (H, W) bool object mask; keypoints outside are ignored.

        Returns:
            Correspondences ``pts2d`` (M, 2) continuous query pixels, ``pts3d`` (M, 3) object
            points, ``weights`` (M,) ``1 - d1/d2`` of the ratio test; ``info`` counts keypoints
            and matches.

        Raises:
            PgposeError: :meth:`attach` was not called.
            ShapeError: malformed image or mask.
        """
        if self._desc is None:
            raise PgposeError(f"correspondence {self.feature_name!r}: call attach(record) before correspond()")
        image = check_image(image, f"correspondence {self.feature_name!r}")
        mask = check_mask(mask, image.shape[:2], f"correspondence {self.feature_name!r}")
        if np.asarray(K).shape != (3, 3):
            raise ShapeError(f"correspondence {self.feature_name!r}: K must be (3, 3), got {np.asarray(K).shape}")
        q = self.extractor.extract(image, mask)
        info = {"source": self.feature_name, "query_keypoints": len(q), "template_keypoints": int(len(self._desc))}
        if len(q) == 0 or len(self._desc) < 2:
            return Correspondences.empty(matches=0, **info)
        k = min(self.cfg.neighbours, len(self._desc))
        idx, dist = knn_descriptors(q.desc, self._desc, k, binary=self.extractor.binary, seed=self.cfg.seed)
        p = self._pts3d[np.clip(idx, 0, None)]  # (Nq, k, 3)
        far = (np.linalg.norm(p - p[:, :1], axis=2) > self._radius) & (idx >= 0)
        has_far = far.any(axis=1)
        j = np.argmax(far, axis=1)
        d1 = dist[:, 0]
        d2 = np.where(has_far, dist[np.arange(len(q)), j], np.inf)
        keep = (idx[:, 0] >= 0) & (d1 < self.cfg.ratio * d2)
        qi = np.nonzero(keep)[0]
        ri = idx[qi, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.where(np.isfinite(d2[qi]), 1.0 - d1[qi] / np.maximum(d2[qi], 1e-12), 1.0)
        info["matches"] = int(len(qi))
        return Correspondences(q.xy[qi].astype(np.float64), self._pts3d[ri].astype(np.float64),
                               np.clip(w, 0.0, 1.0).astype(np.float64), info)


@registry.register("correspondence", "sift", config=ClassicalConfig)
class SiftCorrespondences(TemplateCorrespondences):
    """SIFT keypoints of the query matched to lifted SIFT keypoints of the templates."""

    feature_name = "sift"


@registry.register("correspondence", "orb", config=ClassicalConfig)
class OrbCorrespondences(TemplateCorrespondences):
    """ORB keypoints of the query matched to lifted ORB keypoints of the templates."""

    feature_name = "orb"


@registry.register("correspondence", "akaze", config=ClassicalConfig)
class AkazeCorrespondences(TemplateCorrespondences):
    """AKAZE keypoints of the query matched to lifted AKAZE keypoints of the templates."""

    feature_name = "akaze"


@registry.register("correspondence", "superpoint", config=ClassicalConfig)
class SuperPointCorrespondences(TemplateCorrespondences):
    """SuperPoint keypoints (local weights file) matched to lifted SuperPoint template keypoints."""

    feature_name = "superpoint"
