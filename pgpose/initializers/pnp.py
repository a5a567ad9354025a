"""The ``pnp`` initialiser: correspondences -> PnP-RANSAC -> LM refinement, else retrieval.

The correspondence source is pluggable (``features``: ``learned`` by default, or the classical
``sift``/``orb``/``akaze``/``superpoint``). When the source cannot be built or attached (e.g.
the record has no trained network), or PnP finds fewer than ``min_inliers`` inliers, the pose
comes from the ``retrieval`` initialiser and :attr:`InitResult.fallback` says why.

With ``fit_translation`` (and a query mask), the PnP pose's translation is then moved until its
rendered silhouette's centroid and area match the mask's
(:meth:`~pgpose.initializers.verify.SilhouetteScorer.fit_translation`): coordinates regressed
by a network shrink towards the object's centre where it is unsure, which puts the PnP pose too
close while its rotation is still good. A rotation a few degrees off biases the area match;
with ``fit_depth_steps`` the distance is then searched over ``1 +- fit_depth_range`` for the
best silhouette IoU (off by default: initial ADD(S) 51.7 -> 55.0 % on default-profile ablation
records and 36.7 -> 38.3 % on held-out quick ones, but the demo's box 68.8 -> 50.0 %, and the
refined poses no better).

With ``contour_rounds`` (and a query mask), after the selection below, the PnP pose is fitted
to its correspondences and the mask's outline together
(:func:`~pgpose.initializers.contour.fit_contour`): the correspondences' 3D points may scale
about the object's centre, so their shrinkage no longer sets the distance, the outline does,
and the rotation follows both (initial ADD(S) on default-profile ablation records 54.2 ->
67.5 %, on held-out quick ones 44.2 -> 60.8 %).

With ``select`` (and a query mask), the retrieval pose is computed as well and the two are
compared by rendering: the one whose silhouette overlaps the query mask better is preferred
(``info["selected"]`` records both scores). Learned correspondences of objects that look alike
from several sides (a wedge, a mug without its handle in view) give confident wrong poses that
the silhouette exposes.

The silhouette cannot tell a pose from its near-symmetric turns (a carton end over end), but
the correspondences can. So the hypotheses (the preferred pose, the other one, and, with
``flip_hypotheses``, the preferred pose turned by each near-symmetry of the shape) are ranked
by the share of correspondences they reproject within ``rank_threshold_px``
(:mod:`pgpose.initializers.agreement`) less ``rank_relit_weight`` times their relit score (the
share of the crop's appearance the render at the pose cannot explain under any directional
light: correspondences that agree on a wrong turn leave its shading unexplained); the best is returned, the next ``hypotheses - 1`` go
along as its ``alternatives`` for the pipeline to refine, and ``info["hypotheses"]`` lists
every score and pose (so an evaluation can tell a ranking that missed a right pose from
hypotheses that were all wrong).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from pgpose import registry
from pgpose.config import cfg_field
from pgpose.errors import ConfigError, PgposeError, UnknownComponentError
from pgpose.initializers.agreement import rank_by_agreement
from pgpose.initializers.base import InitResult, check_query
from pgpose.initializers.contour import fit_contour
from pgpose.initializers.retrieval import RetrievalConfig, RetrievalInitializer
from pgpose.initializers.solve import refine_rotation, solve_pnp
from pgpose.initializers.symmetry import near_symmetries, shape_points
from pgpose.initializers.verify import SilhouetteScorer


@dataclass
class PnPConfig:
    """Configuration of the ``pnp`` initialiser."""

    features: str = cfg_field("learned", "correspondence source (registry kind 'correspondence'): learned, sift, akaze, ...")
    correspondence: dict[str, Any] = cfg_field({}, "config of the correspondence source, e.g. {\"ratio\": 0.8}")
    min_inliers: int = cfg_field(12, "fewer RANSAC inliers than this fall back to retrieval")
    threshold_px: float = cfg_field(4.0, "RANSAC reprojection threshold in pixels of the working crop")
    iterations: int = cfg_field(1000, "RANSAC iterations")
    confidence: float = cfg_field(0.999, "RANSAC confidence")
    solver: str = cfg_field("sqpnp", "minimal solver inside RANSAC: sqpnp, epnp, ap3p, p3p")
    fallback: bool = cfg_field(True, "fall back to retrieval when PnP fails")
    retrieval: RetrievalConfig = cfg_field(RetrievalConfig(), "settings of the retrieval fallback")
    seed: int = cfg_field(0, "RANSAC seed")
    select: bool = cfg_field(True, "also run retrieval and prefer the hypothesis whose render overlaps the query mask best")
    select_size: int = cfg_field(128, "longer side (px) at which the hypotheses' silhouettes are compared (at 64 px "
                                      "quick-profile Gaussians render about 6 % too large in area)")
    fit_translation: bool = cfg_field(True, "move the PnP pose's translation so its silhouette's centroid and area match "
                                            "the query mask (PnP on regressed coordinates puts the object too close); "
                                            "kept only where the silhouette IoU improves")
    fit_depth_range: float = cfg_field(0.1, "after the centroid and area fit, search the distance over 1 +- this "
                                            "(fraction) for the best silhouette IoU (area matching is biased by small "
                                            "rotation errors)")
    fit_depth_steps: int = cfg_field(0, "distances tried in that search (0: none; 11 raised the initial ADD(S) on two "
                                        "test sets by 1.7-3.3 points but lowered the demo box by 18.8, refined no better)")
    fit_rotation_rounds: int = cfg_field(0, "after the translation fit, rounds of re-solving the rotation about the "
                                            "fitted centre on all correspondences (Huber IRLS) and fitting the "
                                            "translation again (0: none): PnP trades rotation against a wrong depth; "
                                            "the outline fit below now does that job (with it, initial ADD(S) on the "
                                            "ablation / held-out objects 1: 65.0 / 59.2 %, 0: 67.5 / 60.8 %)")
    rotation_huber_px: float = cfg_field(3.0, "Huber threshold (px) of that rotation re-solve and of the outline fit")
    contour_rounds: int = cfg_field(5, "after the selection, renders of a joint fit of the PnP pose to the "
                                       "correspondences (their 3D points free to scale about the centre) and the query "
                                       "mask's outline (pgpose.initializers.contour; 0: none), kept where the silhouette "
                                       "IoU improves (initial ADD(S) on the ablation / held-out / demo objects, with the "
                                       "rotation re-solve: 0: 54.2 / 44.2 / 81.2 %, 3: 64.2 / 56.7 / 84.4 %, 5: 65.0 / "
                                       "59.2 / 84.4 %; without it, 5: 67.5 / 60.8 / 84.4 %)")
    contour_weight: float = cfg_field(3.0, "weight of the outline term against the correspondences in that fit (initial / "
                                           "refined ADD(S) on the ablation objects, 3 rounds at alpha 0.5: 1: 60.0 / 84.2 %, "
                                           "3: 62.5 / 86.7 %, 10: 65.0 / 83.3 %; at alpha 0.7: 3: 64.2 / 84.2 %, 5: "
                                           "66.7 / 83.3 %)")
    contour_alpha: float = cfg_field(0.7, "rendered alpha taken as the object's outline in that fit (at 128 px the "
                                          "alpha > 0.5 silhouette at the true pose is 1.0-1.6 % too wide, at 0.7 within "
                                          "-0.2..+0.6 %)")
    select_margin: float = cfg_field(0.0, "retrieval is preferred to the PnP pose only when its silhouette IoU is higher by this")
    hypotheses: int = cfg_field(2, "initial poses handed on (best first; the pipeline refines each and keeps the "
                                   "best): the PnP and retrieval poses and the preferred one's near-symmetric turns, "
                                   "ranked by how many correspondences they reproject within rank_threshold_px "
                                   "(with 3 near-symmetries, refined ADD(S) on the ablation / held-out objects: "
                                   "1: 55.8 / 51.7 %, 2: 60.8 / 52.5 %, before the ranking 54.2 / 41.7 %)")
    rank: bool = cfg_field(True, "rank the hypotheses by their agreement with the correspondences (False: the "
                                 "silhouette's preference stands and the others follow in order)")
    rank_threshold_px: float = cfg_field(6.0, "reprojection error (px of the working crop) under which a pose explains a "
                                              "correspondence when ranking the hypotheses (4 / 6 / 10 px gave 60.8 % refined "
                                              "on the ablation objects, held-out 51.7 / 52.5 / 54.2 %)")
    rank_relit_weight: float = cfg_field(1.0, "the ranking score is the agreement minus this times the pose's relit "
                                              "score (the share of the crop's appearance its render cannot explain "
                                              "under any directional light; 0: agreement alone; 1: initial ADD(S) "
                                              "70.8 -> 74.2 % on the default-profile ablation records, 70.8 -> 72.5 % "
                                              "on the held-out ones, init 0.1 s slower)")
    flip_hypotheses: bool = cfg_field(True, "the preferred pose turned by each near-symmetry of the shape (found from "
                                             "points.ply, else the Gaussians' centres) joins the ranked hypotheses")
    flip_max_chamfer: float = cfg_field(0.05, "a near-symmetry maps the point cloud onto itself within this mean distance "
                                              "(fraction of the diameter)")
    flip_max: int = cfg_field(6, "at most this many near-symmetries (they are only ranked, not all refined; 3 -> 6 "
                                 "gave the mug its 90 and 270 degree turns about the axis: +1 frame on each test set)")

    def check(self) -> None:
        """Raise :class:`ConfigError` for values that cannot work."""
        if self.hypotheses < 1:
            raise ConfigError(f"initializer 'pnp': hypotheses must be >= 1, got {self.hypotheses}")
        if not 0.0 <= self.fit_depth_range < 1.0 or self.fit_depth_steps < 0:
            raise ConfigError(f"initializer 'pnp': need 0 <= fit_depth_range < 1 and fit_depth_steps >= 0, got "
                              f"{self.fit_depth_range} and {self.fit_depth_steps}")
        if self.fit_rotation_rounds < 0 or self.rotation_huber_px <= 0:
            raise ConfigError(f"initializer 'pnp': need fit_rotation_rounds >= 0 and rotation_huber_px > 0, got "
                              f"{self.fit_rotation_rounds} and {self.rotation_huber_px}")
        if self.contour_rounds < 0 or self.contour_weight < 0 or not 0.0 < self.contour_alpha < 1.0:
            raise ConfigError(f"initializer 'pnp': need contour_rounds >= 0, contour_weight >= 0 and 0 < contour_alpha "
                              f"< 1, got {self.contour_rounds}, {self.contour_weight} and {self.contour_alpha}")
        if self.rank_threshold_px <= 0:
            raise ConfigError(f"initializer 'pnp': rank_threshold_px must be > 0, got {self.rank_threshold_px}")
        if self.rank_relit_weight < 0:
            raise ConfigError(f"initializer 'pnp': rank_relit_weight must be >= 0, got {self.rank_relit_weight}")
        # A misspelt source or source field is an error here, not a silent fallback to retrieval on
        # every frame later (attach still falls back where a valid source cannot serve a record,
        # e.g. superpoint without its weights file).
        try:
            registry.make_config("correspondence", self.features, self.correspondence)
        except UnknownComponentError as e:
            raise ConfigError(f"initializer 'pnp': features={self.features!r}: {e}") from None


@registry.register("initializer", "pnp", config=PnPConfig)
class PnPInitializer:
    """2D-3D correspondences (learned or template keypoints) + PnP-RANSAC, retrieval fallback."""

    name = "pnp"

    def __init__(self, cfg: PnPConfig | None = None) -> None:
        self.cfg = cfg or PnPConfig()
        self.cfg.check()
        self.source: Any = None
        self.source_error: str | None = None
        self.retrieval = RetrievalInitializer(self.cfg.retrieval) if (self.cfg.fallback or self.cfg.select) else None
        uses_scorer = self.cfg.select or self.cfg.fit_translation or self.cfg.contour_rounds > 0 or self.cfg.rank_relit_weight > 0
        self.scorer = SilhouetteScorer(self.cfg.select_size) if uses_scorer else None
        self.center = np.zeros(3)
        self.flips: list[np.ndarray] = []

    def attach(self, record: Any) -> None:
        """Attach the correspondence source (errors are kept and reported by :meth:`initialize`)
        and the retrieval fallback to ``record``."""
        self.source, self.source_error = None, None
        try:
            src = registry.build("correspondence", self.cfg.features, self.cfg.correspondence)
            src.attach(record)
            self.source = src
        except PgposeError as e:
            self.source_error = f"correspondence source {self.cfg.features!r} unavailable: {e}"
        if self.retrieval is not None:
            self.retrieval.attach(record)
        if self.scorer is not None:
            self.scorer.attach(record.gaussians)
        self.center = record.center
        self.flips = []
        if self.cfg.flip_hypotheses:
            pts = shape_points(record)
            if len(pts) >= 10:
                self.flips = near_symmetries(pts, float(record.meta.diameter), self.cfg.flip_max_chamfer, self.cfg.flip_max)

    def initialize(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> InitResult:
        """Initial pose of a query crop (see the module docstring).

        Args:
            image: (H, W, 3) uint8 RGB crop.
            K: (3, 3) intrinsics of the crop.
            mask: (H, W) bool object mask, when known (restricts keypoints; needed by retrieval).

        Returns:
            The best-ranked hypothesis (the PnP pose with its inlier count and reprojection
            error, the retrieval pose with ``fallback`` set when PnP failed, or a near-symmetric
            turn of either), the next ``hypotheses - 1`` in ``alternatives``, and every
            hypothesis's agreement and pose in ``info["hypotheses"]``.
        """
        t0 = time.perf_counter()
        image, K, mask = check_query(image, K, mask, "initializer 'pnp'")
        info: dict[str, Any] = {"features": self.cfg.features}
        corr = None
        if self.source is None:
            reason = self.source_error or "initializer 'pnp': attach(record) was not called"
        else:
            corr = self.source.correspond(image, K, mask)
            info.update(corr.info)
            info["correspondences"] = len(corr)
            sol = solve_pnp(corr.pts2d, corr.pts3d, K, threshold_px=self.cfg.threshold_px,
                            iterations=self.cfg.iterations, confidence=self.cfg.confidence,
                            solver=self.cfg.solver, seed=self.cfg.seed)
            n_in = int(sol.inliers.sum())
            if sol.T_cam_obj is not None and n_in >= self.cfg.min_inliers:
                matches = (np.asarray(corr.pts2d, np.float64)[sol.inliers], np.asarray(corr.pts3d, np.float64)[sol.inliers])
                res = InitResult(sol.T_cam_obj, self.name, inliers=n_in, reproj_error_px=sol.reproj_error_px,
                                 score=n_in / max(len(corr), 1), info=info, matches=matches)
                res, iou = self._fit(res, K, mask, corr)
                pool = self._select(res, image, K, mask, iou)
                self._contour(res, K, mask, corr, iou)
                res = self._ranked(pool, corr, K, image, mask)
                res.seconds = time.perf_counter() - t0
                return res
            reason = (f"{n_in} PnP inliers < min_inliers={self.cfg.min_inliers} "
                      f"({len(corr)} {self.cfg.features} correspondences)")
            info["inliers"] = n_in
        if self.retrieval is None or not self.cfg.fallback:
            return InitResult(None, self.name, status=f"pnp failed: {reason}", seconds=time.perf_counter() - t0, info=info)
        ret = self.retrieval.initialize(image, K, mask)
        ret.info = {**info, **ret.info}
        res = self._ranked([ret], corr, K, image, mask) if ret.T_cam_obj is not None else ret
        res.fallback = reason
        res.seconds = time.perf_counter() - t0
        return res

    def _fit(self, res: InitResult, K: np.ndarray, mask: np.ndarray | None,
             corr: Any = None) -> tuple[InitResult, float | None]:
        """The PnP pose with its translation fitted to the mask's silhouette (``fit_translation``),
        then ``fit_rotation_rounds`` times its rotation re-solved about the fitted centre on the
        correspondences and its translation fitted again; and the final pose's silhouette IoU
        (None when no fit ran)."""
        if not self.cfg.fit_translation or self.scorer is None or mask is None or not mask.any():
            return res, None
        fit = {"depth_range": self.cfg.fit_depth_range, "depth_steps": self.cfg.fit_depth_steps}
        T, before, after = self.scorer.fit_translation(res.T_cam_obj, K, mask, self.center, **fit)
        rounds = self.cfg.fit_rotation_rounds if corr is not None and len(corr) >= 3 else 0
        for _ in range(rounds):
            T = refine_rotation(T, K, corr.pts2d, corr.pts3d, self.center, huber_px=self.cfg.rotation_huber_px)
            T, _, after = self.scorer.fit_translation(T, K, mask, self.center, **fit)
        res.info = {**res.info, "translation_fit": {"iou_before": round(before, 4), "iou_after": round(after, 4),
                                                    "rotation_rounds": rounds}}
        res.T_cam_obj = T
        return res, after

    def _contour(self, res: InitResult, K: np.ndarray, mask: np.ndarray | None, corr: Any,
                 iou: float | None) -> None:
        """Fit the PnP pose ``res`` (in place) to its correspondences and the mask's outline together
        (``contour_rounds``; :func:`~pgpose.initializers.contour.fit_contour`), kept where its
        silhouette IoU beats ``iou`` (the pose's IoU before). It runs after :meth:`_select`, so the
        PnP and retrieval poses are compared as they came, neither fitted to the outline."""
        if self.cfg.contour_rounds <= 0 or self.scorer is None or mask is None or not mask.any() or len(corr) < 3:
            return
        if iou is None:
            iou = self.scorer.iou(res.T_cam_obj, K, mask)
        T = fit_contour(res.T_cam_obj, K, mask, self.scorer, corr.pts2d, corr.pts3d, corr.weights,
                        contour_weight=self.cfg.contour_weight, rounds=self.cfg.contour_rounds,
                        huber_px=self.cfg.rotation_huber_px, center=self.center,
                        alpha_threshold=self.cfg.contour_alpha)
        after = self.scorer.iou(T, K, mask)
        kept = after > iou
        res.info = {**res.info, "contour_fit": {"iou_before": round(iou, 4), "iou_after": round(after, 4), "kept": kept}}
        if kept:
            res.T_cam_obj = T

    def _ranked(self, pool: list[InitResult], corr: Any, K: np.ndarray, image: np.ndarray | None = None,
                mask: np.ndarray | None = None) -> InitResult:
        """The best of ``pool``, its preferred pose's near-symmetric turns and the alternatives its
        members came with (the retrieval runner-ups), ranked by
        :func:`~pgpose.initializers.agreement.correspondence_agreement` less ``rank_relit_weight``
        times the relit score against ``image`` and ``mask`` where both are given (ties, and every
        pose when there are no correspondences, keep the pool's order); the next ``hypotheses - 1``
        become its ``alternatives``."""
        first = pool[0]
        runners_up = [a for p in pool for a in p.alternatives if a.T_cam_obj is not None]  # e.g. retrieval.alternatives
        pool = [*pool, *(InitResult(first.T_cam_obj @ S, f"{first.name}+flip{i}") for i, S in enumerate(self.flips)),
                *runners_up]
        for p in pool:
            p.alternatives = []
        relits: list[float | None] = [None] * len(pool)
        if self.cfg.rank and corr is not None and len(corr) > 0:
            order, scores = rank_by_agreement([p.T_cam_obj for p in pool], K, corr.pts2d, corr.pts3d, corr.weights,
                                              self.cfg.rank_threshold_px)
            w = self.cfg.rank_relit_weight
            if w > 0 and self.scorer is not None and image is not None and mask is not None and mask.any():
                relits = [self.scorer.relit(p.T_cam_obj, K, image, mask) for p in pool]
                key = [a - w * float(r) for a, r in zip(scores, relits)]
                order = sorted(range(len(pool)), key=lambda i: -key[i])  # sorted() is stable
        else:
            order, scores = list(range(len(pool))), [None] * len(pool)
        best = pool[order[0]]
        best.alternatives = [pool[i] for i in order[1:self.cfg.hypotheses]]
        ranking = [{"pose": p.name, "agreement": None if a is None else round(a, 4),
                    **({} if r is None else {"relit": round(r, 4)}),
                    "T_cam_obj": np.round(p.T_cam_obj, 6).tolist()} for p, a, r in zip(pool, scores, relits)]
        best.info = {**first.info, **best.info, "hypotheses": [ranking[i] for i in order]}
        if corr is not None and len(corr) > 0:
            w = np.ones(len(corr)) if corr.weights is None else np.asarray(corr.weights, np.float64)
            best.correspondences = (np.asarray(corr.pts2d, np.float64), np.asarray(corr.pts3d, np.float64), w)
        return best

    def _select(self, pnp: InitResult, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None,
                iou_pnp: float | None = None) -> list[InitResult]:
        """``[PnP pose, retrieval pose]``, or the other way round when the retrieval pose's
        silhouette fits the query mask better (``iou_pnp``: the PnP pose's IoU when already
        known); just ``[PnP pose]`` without ``select``, a mask or a retrieval pose."""
        if not self.cfg.select or self.scorer is None or self.retrieval is None or mask is None or not mask.any():
            return [pnp]
        ret = self.retrieval.initialize(image, K, mask)
        if ret.T_cam_obj is None:
            return [pnp]
        iou_p = self.scorer.iou(pnp.T_cam_obj, K, mask) if iou_pnp is None else iou_pnp
        iou_r = self.scorer.iou(ret.T_cam_obj, K, mask)
        chosen, other = (ret, pnp) if iou_r > iou_p + self.cfg.select_margin else (pnp, ret)
        chosen.info = {**pnp.info, **ret.info, **chosen.info,
                       "selected": {"pose": chosen.name, "pnp_iou": round(iou_p, 4), "retrieval_iou": round(iou_r, 4),
                                    "pnp_inliers": pnp.inliers}}
        return [chosen, other]
