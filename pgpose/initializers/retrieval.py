"""The ``retrieval`` initialiser (GS-Pose style): the best-matching template, rotated in plane.

The query crop's mask and masked image are compared with every template's (see
:mod:`pgpose.initializers.appearance`) at in-plane angles over the full circle, coarsely and
then finely around the best few candidates. The best template gives the rotation, composed with
the in-plane angle and with the small rotation that brings the object's centre from the optical
axis onto its viewing ray in the query; the distance follows from the ratio of the mask radii
and focal lengths, the object centre's image position from the mask centroid and the
template's own centroid offset.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from pgpose.config import cfg_field
from pgpose.errors import PgposeError
from pgpose.initializers.appearance import (
    MaskFrame,
    describe,
    mask_frame,
    rot2,
    shading_basis,
    shading_similarity,
    to_gray,
)
from pgpose.initializers.base import InitResult, check_query
from pgpose.registry import register
from pgpose.templates import TemplateSet, load_templates, rotation_between


@dataclass
class RetrievalConfig:
    """Configuration of the ``retrieval`` initialiser."""

    size: int = cfg_field(48, "side of the normalised canvas the views are compared on (px)")
    angle_step_deg: float = cfg_field(10.0, "step of the coarse in-plane rotation search (degrees)")
    fine_step_deg: float = cfg_field(2.0, "step of the fine search around the best coarse angles (degrees)")
    candidates: int = cfg_field(4, "best (template, angle) pairs refined by the fine search")
    alternatives: int = cfg_field(0, "runner-up matches (of those candidates, best first) returned as alternative "
                                     "hypotheses; the pnp initialiser ranks them with the others")
    mask_weight: float = cfg_field(0.5, "weight of the mask similarity against the edge similarity")
    gray_weight: float = cfg_field(1.0, "weight of the normalised grey-level similarity against the edge similarity")
    radius_percentile: float = cfg_field(98.0, "percentile of mask-pixel distances used as the view's radius")
    shading_weight: float = cfg_field(0.0, "weight of the shading similarity: the share of the query's grey-level "
                                           "variance over a template's silhouette that a light on the template's "
                                           "normals explains (a first-order fit, any direction; see "
                                           "pgpose.initializers.appearance.shading_basis; 0: off. At 1 on the "
                                           "default-profile EPYC records, initial / refined ADD(S): ablation "
                                           "71.7 / 87.5 -> 74.2 / 86.7 %, held-out 65.0 / 83.3 -> 65.0 / 81.7 %; "
                                           "+0.02 s a retrieval, the wide search's pool of 48 0.16 -> 0.33 s)")


@register("initializer", "retrieval", config=RetrievalConfig)
class RetrievalInitializer:
    """Template retrieval with in-plane rotation search; translation from the mask."""

    name = "retrieval"

    def __init__(self, cfg: RetrievalConfig | None = None) -> None:
        self.cfg = cfg or RetrievalConfig()
        self.templates: TemplateSet | None = None
        self._edges: np.ndarray | None = None
        self._masks: np.ndarray | None = None
        self._grays: np.ndarray | None = None
        self._bases: np.ndarray | None = None
        self._supports: np.ndarray | None = None
        self._frames: list[MaskFrame] = []
        self._center = np.zeros(3)

    def attach(self, record: Any) -> None:
        """Describe the record's templates (rendered on demand, see :func:`load_templates`)."""
        self.attach_templates(load_templates(record))

    def attach_templates(self, templates: TemplateSet) -> None:
        """Use ``templates`` directly (no record)."""
        edges, masks, grays, frames, keep, bases, supports = [], [], [], [], [], [], []
        for i in range(len(templates)):
            m = templates.mask[i]
            if m.sum() < 4:
                continue
            f = mask_frame(m, self.cfg.radius_percentile)
            e, mm, gg = describe(to_gray(templates.rgb[i]), m, f, np.zeros(1), self.cfg.size)
            edges.append(e[0])
            masks.append(mm[0])
            grays.append(gg[0])
            frames.append(f)
            keep.append(i)
            if self.cfg.shading_weight > 0:
                b, sup = shading_basis(templates.normal[i], m, f, self.cfg.size)
                bases.append(b)
                supports.append(sup)
        if not keep:
            raise PgposeError("retrieval: no template shows the object (all rendered masks are empty)")
        self.templates = templates
        self._index = np.asarray(keep)
        self._edges, self._masks, self._grays, self._frames = np.stack(edges), np.stack(masks), np.stack(grays), frames
        self._bases = np.stack(bases) if bases else None  # (T, P, 4)
        self._supports = np.stack(supports) if supports else None  # (T, P)
        self._center = templates.center

    def _scores(self, gray: np.ndarray, mask: np.ndarray, frame: MaskFrame, angles: np.ndarray) -> np.ndarray:
        e, m, g = describe(gray, mask, frame, angles, self.cfg.size)
        s = (e @ self._edges.T + self.cfg.mask_weight * (m @ self._masks.T)
             + self.cfg.gray_weight * (g @ self._grays.T))  # (A, T)
        if self._bases is not None and self.cfg.shading_weight > 0:
            s = s + self.cfg.shading_weight * shading_similarity(g, self._bases, self._supports)
        return s

    def initialize(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> InitResult:
        """Initial pose of a query crop.

        Args:
            image: (H, W, 3) uint8 RGB crop.
            K: (3, 3) intrinsics of the crop.
            mask: (H, W) bool object mask of the crop (required).

        Returns:
            The pose; ``status`` explains a failure (no mask, empty mask).
        """
        t0 = time.perf_counter()
        if self._edges is None:
            raise PgposeError("initializer 'retrieval': call attach(record) before initialize()")
        image, K, mask = check_query(image, K, mask, "initializer 'retrieval'")
        if mask is None or mask.sum() < 4:
            why = "no query mask" if mask is None else "the query mask is empty"
            return InitResult(None, self.name, status=f"retrieval needs the object's mask: {why}",
                              seconds=time.perf_counter() - t0)
        gray = to_gray(image)
        frame = mask_frame(mask, self.cfg.radius_percentile)
        coarse = np.deg2rad(np.arange(0.0, 360.0, max(self.cfg.angle_step_deg, 0.1)))
        s = self._scores(gray, mask, frame, coarse)
        order = np.argsort(-s, axis=None)[: max(1, self.cfg.candidates)]
        step = np.deg2rad(self.cfg.angle_step_deg)
        fine_step = np.deg2rad(max(self.cfg.fine_step_deg, 0.01))
        found: list[tuple[float, float, int]] = []  # (score, angle, template) per coarse candidate
        for flat in order:
            ai, ti = np.unravel_index(flat, s.shape)
            offs = np.arange(-step / 2, step / 2 + 1e-9, fine_step)
            fine = coarse[ai] + offs
            fs = self._scores(gray, mask, frame, fine)[:, ti]
            j = int(np.argmax(fs))
            found.append((float(fs[j]), float(fine[j]), int(ti)))
        found.sort(key=lambda f: -f[0])  # stable: ties keep the coarse ranking
        norm = 1.0 + self.cfg.mask_weight + self.cfg.gray_weight + max(self.cfg.shading_weight, 0.0)
        results = [InitResult(self.pose_from_match(ti, angle, frame, K), self.name if k == 0 else f"{self.name}#{k + 1}",
                              score=score / norm, info={"template": int(self._index[ti]),
                                                        "inplane_deg": float(np.rad2deg(angle) % 360.0)})
                   for k, (score, angle, ti) in enumerate(found[: 1 + max(0, self.cfg.alternatives)])]
        best = results[0]
        best.alternatives = results[1:]
        best.seconds = time.perf_counter() - t0
        return best

    def pose_from_match(self, ti: int, angle: float, frame: MaskFrame, K: np.ndarray) -> np.ndarray:
        """``T_cam_obj`` in the query camera given the matched template and in-plane angle.

        The query view rotated by ``angle`` about its centroid and scaled by
        ``radius_t / radius_q`` matches template ``ti``: the query camera is the template
        camera rotated by ``-angle`` about its optical axis, then turned so the axis points along
        the ray of the object centre in the query, at the distance implied by the scale.

        Shape:
            K (3, 3) -> (4, 4)
        """
        tpl = self.templates
        i = int(self._index[ti])
        ft = self._frames[ti]
        Kt = tpl.K[i]
        Tt = tpl.T_cam_obj[i]
        scale = frame.radius / ft.radius  # query px per template px
        c_t = Kt[:2, 2]  # the centre projects to the template's principal point (look-at)
        c_q = frame.centroid + scale * rot2(-angle) @ (c_t - ft.centroid)
        d_t = float(np.linalg.norm(Tt[:3, :3] @ self._center + Tt[:3, 3]))
        f_t = float(np.sqrt(Kt[0, 0] * Kt[1, 1]))
        f_q = float(np.sqrt(K[0, 0] * K[1, 1]))
        d_q = d_t * (f_q / f_t) / scale
        ray = np.linalg.solve(K, np.array([c_q[0], c_q[1], 1.0]))
        ray /= np.linalg.norm(ray)
        Rz = np.eye(3)
        Rz[:2, :2] = rot2(-angle)
        R = rotation_between(np.array([0.0, 0.0, 1.0]), ray) @ Rz @ Tt[:3, :3]
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = d_q * ray - R @ self._center
        return T
