"""``PosePipeline``: the online stage, from an RGB image to the object's 6D pose.

Steps of :meth:`PosePipeline.estimate`:

1. *segmentation*: the given mask, or the learned segmenter (localise in the full frame, then
   segment the crop), see :mod:`pgpose.pose.query`;
2. *crop*: a square window around the object with a margin, resized to the working size;
   the crop's K is exact (:mod:`pgpose.pose.crop`), so the pose found in the crop is the pose
   in the given image's camera;
3. *init*: the variant's initialiser (``pnp`` with its retrieval fallback, or ``retrieval``);
   where the pipeline segmented the query itself and the initial pose explains most of the
   correspondences (``init_mask_agreement``), the crop is re-segmented with its silhouette;
4. *refine*: the variant's refiner (``gs`` or ``none``) on each hypothesis (by default ranked
   after the coarse stages, the winner alone refined at the fine stage), the best kept; for an
   object with a spin axis (a mug), turns of it about that axis scored by silhouette
   (``spin_step_deg``, :mod:`pgpose.initializers.spin`); where the pipeline segmented the query
   itself, the mask rounds (re-segment with the refined silhouette, refine again);
5. *flip check* (off by default): a refined pose whose render cannot explain the crop under
   any directional light is compared with its near-symmetric turns (``flip_check``);
6. *wide search*: where the refined pose fits the crop poorly (its relit score or silhouette
   IoU, ``wide_relit`` / ``wide_iou``), retrieval matches in other basins are refined and
   ranked as the hypotheses were, and the winner replaces the pose where its loss is lower and
   the crop's shading agrees with it clearly better (``wide_search``, :mod:`pgpose.pose.wide`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from pgpose.errors import ShapeError
from pgpose.features.base import check_image
from pgpose.initializers.agreement import correspondence_agreement
from pgpose.initializers.retrieval import RetrievalInitializer
from pgpose.initializers.spin import SpinAxis, aligned_iou, far_maxima, score_turns, spin_axis, turn_spread
from pgpose.initializers.symmetry import shape_points
from pgpose.initializers.verify import SilhouetteScorer
from pgpose.pose.crop import Crop, cut, make_crop, mask_bbox, square_window
from pgpose.pose.query import Localisation, QueryLocator
from pgpose.pose.result import PoseResult
from pgpose.pose.settings import PipelineConfig
from pgpose.pose.wide import WideCandidates
from pgpose.refiners.base import accepts_keyword, accepts_matches
from pgpose.segmenters.grabcut import grabcut_with_silhouette, mask_iou, silhouette_band
from pgpose.types import check_K
from pgpose.variants import ResolvedVariant, resolve


class PosePipeline:
    """Estimates the pose of one object (one record) in query images.

    Args:
        record: the object's :class:`~pgpose.record.ObjectRecord`.
        variant: a :class:`~pgpose.variants.ResolvedVariant` or a variant string (``full``,
            ``no-pnp``, ``pgs+retrieval+none`` ...); its initializer and refiner are used.
        query_segmenter: ``learned``, ``dataset`` or ``none`` (see :mod:`pgpose.pose.query`).
        overrides: ``slot.field=value`` overrides applied when ``variant`` is a string.
        working_size, margin, hypothesis_tolerance, hypothesis_agreement, mask_rounds,
        flip_check, flip_margin, flip_tolerance: override the variant's ``pipeline`` settings
        (:class:`~pgpose.pose.settings.PipelineConfig`, where each is explained; ``--set
        pipeline.KEY=VALUE`` on the command line); None keeps the variant's value.

    Raises:
        ConfigError / UnknownComponentError: a bad variant, override or query segmenter.
    """

    def __init__(self, record: Any, variant: ResolvedVariant | str = "full", query_segmenter: str = "learned",
                 overrides: Sequence[str] = (), working_size: int | None = None, margin: float | None = None,
                 hypothesis_tolerance: float | None = None, hypothesis_agreement: float | None = None,
                 mask_rounds: int | None = None, flip_check: float | None = None, flip_margin: float | None = None,
                 flip_tolerance: float | None = None) -> None:
        self.record = record
        self.variant = resolve(variant, list(overrides)) if isinstance(variant, str) else variant
        # a variant resolved before the pipeline slot existed (an older variant.json) has no settings
        cfg = self.variant.config("pipeline") if "pipeline" in self.variant.components else PipelineConfig()
        given = {"working_size": working_size, "margin": margin, "hypothesis_tolerance": hypothesis_tolerance,
                 "hypothesis_agreement": hypothesis_agreement, "mask_rounds": mask_rounds, "flip_check": flip_check,
                 "flip_margin": flip_margin, "flip_tolerance": flip_tolerance}
        cfg = dataclasses.replace(cfg, **{k: v for k, v in given.items() if v is not None})
        cfg.check()
        self.settings = cfg
        self.working_size = int(cfg.working_size)
        self.margin = float(cfg.margin)
        self.hypothesis_tolerance = float(cfg.hypothesis_tolerance)
        self.hypothesis_agreement = float(cfg.hypothesis_agreement)
        self.mask_rounds = int(cfg.mask_rounds)
        self.flip_check = float(cfg.flip_check)
        self.flip_margin = float(cfg.flip_margin)
        self.flip_tolerance = float(cfg.flip_tolerance)
        self._scorer: SilhouetteScorer | None = None
        self._wide: WideCandidates | None = None
        self.spin = self._find_spin_axis(record) if cfg.spin_step_deg > 0 else None
        self.locator = QueryLocator(record, query_segmenter, cfg.query)
        self.initializer = self.variant.build("initializer")
        self.initializer.attach(record)
        self.refiner = self.variant.build("refiner")
        self.refiner.attach(record)
        self._refiner_takes_matches = accepts_matches(self.refiner)
        self._refiner_takes_again = accepts_keyword(self.refiner, "again")
        self._refines = self.variant.components.get("refiner") != "none"  # the initial-pose mask serves the refiner

    def crop_for(self, K: np.ndarray, bbox: tuple[float, float, float, float]) -> Crop:
        """The working crop around ``bbox`` (image K ``(3, 3)``)."""
        return make_crop(K, *square_window(bbox, self.margin), self.working_size)

    def estimate(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> PoseResult:
        """Estimate the object's pose in one image.

        Args:
            image: (H, W, 3) uint8 RGB, a full camera frame or a crop.
            K: (3, 3) intrinsics of ``image``.
            mask: (H, W) bool object mask of ``image``, when known.

        Returns:
            The pose in ``image``'s camera and what each stage reported; ``status`` is ``"ok"``
            or the reason there is no pose (object not found, initialiser failure).

        Raises:
            ShapeError: malformed image, K or mask.
        """
        t_all = time.perf_counter()
        image = check_image(image, "PosePipeline.estimate")
        K = check_K(K, "PosePipeline.estimate: K")
        h, w = image.shape[:2]
        if mask is not None:
            mask = np.asarray(mask, bool)
            if mask.shape != (h, w):
                raise ShapeError(f"PosePipeline.estimate: mask of shape {mask.shape} does not match the image {(h, w)}")
        timings: dict[str, float] = {}
        notes: list[str] = []

        def done(status: str, **kw: Any) -> PoseResult:
            timings["total"] = time.perf_counter() - t_all
            return PoseResult(status=status, timings=timings, notes=notes, **kw)

        t = time.perf_counter()
        if mask is not None:
            loc = Localisation(mask_bbox(mask), mask, 1.0, "mask given")
            if loc.bbox is None:
                timings["segmentation"] = time.perf_counter() - t
                return done("object not found: the given mask is empty", T_cam_obj=None, T_init=None)
        else:
            loc = self.locator.locate(image, K)
            if self.locator.can_segment() and loc.bbox is None:
                timings["segmentation"] = time.perf_counter() - t
                notes.append(loc.note)
                return done("object not found in the image", T_cam_obj=None, T_init=None)
        notes.append(loc.note)
        timings["segmentation"] = time.perf_counter() - t

        t = time.perf_counter()
        crop = self.crop_for(K, loc.bbox if loc.bbox is not None else (0.0, 0.0, float(w), float(h)))
        crop_img = cut(image, crop)
        crop_mask = cut(loc.mask, crop) if loc.mask is not None else None
        timings["crop"] = time.perf_counter() - t
        if crop_mask is None and self.locator.can_segment():
            t = time.perf_counter()
            crop_mask, score = self.segment_working_crop(image, K, loc, crop, crop_img)
            timings["segmentation"] += time.perf_counter() - t
            notes.append(f"learned segmenter: crop mask score {score:.2f}")
        if crop_mask is not None and not crop_mask.any():
            return done("object not found: empty mask in the working crop", T_cam_obj=None, T_init=None, bbox=crop.bbox)

        t = time.perf_counter()
        init = self.initializer.initialize(crop_img, crop.K, crop_mask)
        timings["init"] = time.perf_counter() - t
        init_info = init.summary()
        if init.fallback:
            notes.append(f"pnp fell back to retrieval: {init.fallback}")
        if init.T_cam_obj is None:
            return done(init.status, T_cam_obj=None, T_init=None, initializer=init_info, bbox=crop.bbox)

        t = time.perf_counter()
        if mask is None and crop_mask is not None and self.settings.init_mask_agreement > 0 and self._refines:
            crop_mask = self._init_mask(crop_img, crop.K, crop_mask, init, notes)
        ref = self._refine_best(crop_img, crop.K, crop_mask, init)
        if crop_mask is not None and ref.name != "none" and self.spin is not None:
            ref = self._check_spin(crop_img, crop.K, crop_mask, ref)
        if self.mask_rounds and mask is None and crop_mask is not None and ref.name != "none":
            ref, crop_mask = self._mask_rounds(crop_img, crop.K, crop_mask, init, ref)
        relit = None
        if crop_mask is not None and ref.name != "none":
            ref, relit = self._check_flips(crop_img, crop.K, crop_mask, ref)
        quality = self._quality(crop_img, crop.K, crop_mask, ref, relit)
        if crop_mask is not None and ref.name != "none":
            ref, quality = self._wide_search(crop_img, crop.K, crop_mask, init, ref, quality)
        timings["refine"] = time.perf_counter() - t
        if ref.status != "ok":
            notes.append(f"refiner {ref.name}: {ref.status}")
        return done("ok", T_cam_obj=ref.T_cam_obj, T_init=init.T_cam_obj, initializer=init_info,
                    refiner=ref.summary(), bbox=crop.bbox, quality=quality)

    def segment_working_crop(self, image: np.ndarray, K: np.ndarray, loc: Localisation, crop: Crop,
                             crop_img: np.ndarray) -> tuple[np.ndarray, float]:
        """The learned segmenter's ``(mask, score)`` of the working crop ``crop_img``, cut from
        ``image`` by ``crop``: the localisation's probabilities as its prior, the crop's window
        at the detail scale for GrabCut (:meth:`~pgpose.pose.query.QueryLocator.segment_crop`)."""
        prior = cut(loc.prob, crop) if loc.prob is not None else None
        return self.locator.segment_crop(crop_img, prior, self._detail(image, K, crop))

    def _quality(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None, ref: Any,
                 relit: float | None = None) -> dict[str, float]:
        """:attr:`PoseResult.quality` of a refined pose against the crop and its mask (``relit``:
        the pose's relit score where the flip check already computed it)."""
        quality: dict[str, float] = {}
        if mask is not None and mask.any():
            scorer = self._silhouette_scorer()
            sil = scorer.silhouette(ref.T_cam_obj, K, mask.shape)
            quality["silhouette_iou"] = mask_iou(sil, mask) if sil is not None else 0.0
            quality["relit"] = float(relit) if relit is not None else float(scorer.relit(ref.T_cam_obj, K, image, mask))
        spread = (getattr(ref, "info", None) or {}).get("spin", {}).get("spread_deg")
        if spread is not None:
            quality["spin_spread_deg"] = float(spread)
        return quality

    def _detail(self, image: np.ndarray, K: np.ndarray, crop: Crop) -> np.ndarray | None:
        """The working crop's window at ``detail_scale`` times its resolution, at most the
        image's own (None where that adds nothing or the segmenter takes no detail)."""
        scale = int(getattr(getattr(self.locator.segmenter, "cfg", None), "detail_scale", 1))
        size = min(self.working_size * scale, crop.side)
        if scale <= 1 or size <= self.working_size:
            return None
        return cut(image, make_crop(K, crop.x0, crop.y0, crop.side, size))

    def _silhouette_scorer(self) -> SilhouetteScorer:
        if self._scorer is None:
            self._scorer = SilhouetteScorer(size=self.working_size)
            self._scorer.attach(self.record.gaussians)
        return self._scorer

    def _check_flips(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray, ref: Any) -> tuple[Any, float | None]:
        """A near-symmetric turn of a refined pose that its render cannot explain, where a turn
        explains the crop clearly better (see ``flip_check``); ``info["flip_check"]`` says what
        was scored and tried. Returns the pose kept and its relit score (None where none was
        computed)."""
        flips = getattr(self.initializer, "flips", None) or []
        if not flips or self.flip_check >= 1.0 or not np.isfinite(ref.loss):
            return ref, None
        scorer = self._silhouette_scorer()
        score = scorer.relit(ref.T_cam_obj, K, image, mask)
        if score <= self.flip_check:
            return ref, score
        turned = [scorer.relit(ref.T_cam_obj @ S, K, image, mask) for S in flips]
        i = int(np.argmin(turned))
        info: dict[str, Any] = {"relit": round(score, 4), "turns": [round(t, 4) for t in turned]}
        best, best_score = ref, score
        if turned[i] < score - self.flip_margin:
            r = self.refiner.refine(image, K, mask, ref.T_cam_obj @ flips[i])
            s = scorer.relit(r.T_cam_obj, K, image, mask)
            ok = bool(np.isfinite(r.loss) and r.loss <= ref.loss * (1.0 + self.flip_tolerance) and s < score - self.flip_margin)
            info["tried"] = {"flip": i, "relit": round(s, 4), "loss": round(float(r.loss), 6), "kept": ok}
            if ok:
                r.info = {**ref.info, **r.info, "from": f"{ref.info.get('from', 'init')}+flip{i}"}
                _continues(r, ref)
                best, best_score = r, s
        best.info = {**best.info, "flip_check": info}
        return best, best_score

    def _wide_candidates(self) -> WideCandidates | None:
        """The wide search's candidate source (built on first use from the initialiser's
        retrieval templates), None where it is off or the initialiser has no retrieval."""
        if self.settings.wide_search <= 0:
            return None
        if self._wide is None:
            ret = self.initializer if isinstance(self.initializer, RetrievalInitializer) else \
                getattr(self.initializer, "retrieval", None)
            if not isinstance(ret, RetrievalInitializer) or ret.templates is None:
                return None
            s = self.settings
            self._wide = WideCandidates(ret.templates, s.wide_pool, s.wide_search, s.wide_min_turn_deg, ret.cfg)
        return self._wide

    def _wide_search(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray, init: Any, ref: Any,
                     quality: dict[str, float]) -> tuple[Any, dict[str, float]]:
        """Where the refined pose ``ref`` fits the crop poorly (its ``quality``, see
        :meth:`_quality`, against ``wide_relit`` and ``wide_iou``), the best of ``wide_search``
        retrieval matches in other basins, refined and ranked as the hypotheses are, where its
        loss is lower and its relit score lower by ``wide_relit_margin``; else ``ref``.
        ``info["wide_search"]`` says what was scored and tried (absent where the pose fitted
        well enough). Returns the pose kept and its quality."""
        source = self._wide_candidates()
        if source is None or not np.isfinite(ref.loss) or "relit" not in quality:
            return ref, quality
        s = self.settings
        relit, iou = quality["relit"], quality["silhouette_iou"]
        if relit <= s.wide_relit and iou >= s.wide_iou:
            return ref, quality
        info: dict[str, Any] = {"relit": round(float(relit), 4), "iou": round(float(iou), 4)}
        tried = [ref.T_cam_obj, *(c.T_cam_obj for c in [init, *init.alternatives] if c.T_cam_obj is not None)]
        cands = source(image, K, mask, tried)
        info["candidates"] = len(cands)
        best = ref
        if cands:
            for i, c in enumerate(cands):
                c.name = f"wide{i}"
            lead = cands[0]
            lead.alternatives, lead.correspondences = cands[1:], init.correspondences
            r = self._refine_best(image, K, mask, lead, relit_weight=s.wide_relit_weight)
            r_relit = self._silhouette_scorer().relit(r.T_cam_obj, K, image, mask)
            ok = bool(np.isfinite(r.loss) and r.loss < ref.loss and r_relit <= relit - s.wide_relit_margin)
            info["tried"] = {"from": r.info.get("from"), "loss": round(float(r.loss), 6),
                             "relit": round(float(r_relit), 4), "kept": ok}
            hyps = r.info.pop("hypotheses", None)
            if hyps is not None:
                info["hypotheses"] = hyps
            if ok:
                r.info = {**ref.info, **r.info}
                best = _continues(r, ref)
                quality = self._quality(image, K, mask, best, r_relit)
        best.info = {**best.info, "wide_search": info}
        return best, quality

    def _find_spin_axis(self, record: Any) -> SpinAxis | None:
        """The record's spin axis (:func:`~pgpose.initializers.spin.spin_axis`), None without one
        or where the object is symmetric (its turns do not change ADD-S, and the record says so)."""
        if bool(getattr(getattr(record, "meta", None), "symmetric", False)):
            return None
        pts = shape_points(record)
        if len(pts) < 10:
            return None
        axis = spin_axis(pts, float(record.meta.diameter), self.settings.spin_max_chamfer)
        return axis if axis is not None and axis.chamfer >= self.settings.spin_min_chamfer else None

    def _check_spin(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray, ref: Any) -> Any:
        """The refined pose, or a turn of it about the spin axis whose silhouette fits the mask
        clearly better and whose refinement ends at a lower loss; ``info["spin"]`` says what
        was scored and tried."""
        assert self.spin is not None
        scorer = self._silhouette_scorer()
        reach = int(self.settings.spin_shift_px)
        base, angles, scores, poses = score_turns(scorer, self.spin, ref.T_cam_obj, K, mask,
                                                  self.settings.spin_step_deg, reach)
        cand = far_maxima(angles, scores, self.settings.spin_min_turn_deg)
        info: dict[str, Any] = {"iou": round(base, 4)}
        best, at, best_iou = ref, 0.0, base
        if len(cand) and np.isfinite(ref.loss):
            i = int(cand[np.argmax(scores[cand])])
            info.update({"turn_deg": float(angles[i]), "turn_iou": round(float(scores[i]), 4)})
            if scores[i] >= base - self.settings.spin_margin:
                extra = {"again": True} if self._refiner_takes_again and self.settings.spin_fine_only else {}
                r = self.refiner.refine(image, K, mask, poses[i], **extra)
                r_iou = aligned_iou(scorer, r.T_cam_obj, K, mask, reach)[0]
                ok = bool(np.isfinite(r.loss) and r.loss < ref.loss and r_iou >= base + self.settings.spin_gain)
                info["tried"] = {"loss": round(float(r.loss), 6), "iou": round(r_iou, 4)}
                if ok and self.settings.spin_relit_margin < 1.0:
                    # a part turned in front of the body leaves the outline alone; its shading does not
                    relit_base = scorer.relit(ref.T_cam_obj, K, image, mask)
                    relit_turn = scorer.relit(r.T_cam_obj, K, image, mask)
                    info["tried"]["relit"] = [round(relit_base, 4), round(relit_turn, 4)]
                    ok = relit_turn <= relit_base + self.settings.spin_relit_margin
                info["tried"]["kept"] = ok
                if ok:
                    r.info = {**ref.info, **r.info, "from": f"{ref.info.get('from', 'init')}+spin{angles[i]:.0f}"}
                    _continues(r, ref)
                    best, at, best_iou = r, float(angles[i]), r_iou
        info["spread_deg"] = turn_spread(np.append(angles, 0.0), np.append(scores, base), best_iou, at,
                                         self.settings.spin_spread_iou)
        best.info = {**best.info, "spin": info}
        return best

    def _mask_rounds(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray, init: Any,
                     ref: Any) -> tuple[Any, np.ndarray]:
        """Re-segment with the refined pose's silhouette and refine again (``mask_rounds`` times);
        the last refinement and the mask it was refined against.

        Whether each round changed the mask, and the new mask's IoU with the previous one, go
        into ``info["mask_rounds"]``; a round whose GrabCut did not run or disagreed ends them.
        """
        rounds = []
        for _ in range(self.mask_rounds):
            sil = self._silhouette_scorer().silhouette(ref.T_cam_obj, K, mask.shape)
            if sil is None:
                break
            new, ok = grabcut_with_silhouette(image, mask, sil)
            rounds.append({"changed": bool(ok), "iou_with_previous": round(mask_iou(new, mask), 4)})
            if not ok:
                break
            mask = new
            src = next((c for c in [init, *init.alternatives] if c.name == ref.info.get("from")), init)
            extra = self._match_kwargs(src)
            if self._refiner_takes_again:
                extra["again"] = True
            again = self.refiner.refine(image, K, mask, ref.T_cam_obj, **extra)
            again.info = {**ref.info, **again.info}
            _continues(again, ref)
            ref = again
        if rounds:
            ref.info = {**ref.info, "mask_rounds": rounds}
        return ref, mask

    def _init_mask(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray, init: Any, notes: list[str]) -> np.ndarray:
        """The crop's mask re-segmented with the initial pose's silhouette (``init_mask_mode``:
        GrabCut with it as the prior, or the mask clipped to it), where the initial pose explains
        at least ``init_mask_agreement`` of the correspondences; otherwise, and where GrabCut did
        not run or disagreed with the mask, ``mask`` itself. A note says when it changed."""
        hyps = init.info.get("hypotheses") or []
        agreement = hyps[0].get("agreement") if hyps else None
        if agreement is None or agreement < self.settings.init_mask_agreement:
            return mask
        sil = self._silhouette_scorer().silhouette(init.T_cam_obj, K, mask.shape)
        if sil is None:
            return mask
        band = int(self.settings.init_mask_band)
        if self.settings.init_mask_mode == "clip":
            new = mask & silhouette_band(sil, band)
            ok = bool(new.any())
        else:
            new, ok = grabcut_with_silhouette(image, mask, sil, band=band)
        if ok:
            notes.append(f"mask re-segmented with the initial pose (agreement {agreement:.2f}, IoU with the first "
                         f"{mask_iou(new, mask):.3f})")
            return new
        return mask

    def _match_kwargs(self, hypothesis: Any) -> dict[str, Any]:
        """``{"matches": ...}`` for the refiner where it takes them and ``hypothesis`` has them."""
        if self._refiner_takes_matches and hypothesis.matches is not None:
            return {"matches": hypothesis.matches}
        return {}

    def _refine_best(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None, init: Any,
                     relit_weight: float | None = None) -> Any:
        """Refine the initial pose and its alternatives (``init.alternatives``); keep the best.

        Each loss is first weighed by ``1 + hypothesis_relit_weight * relit`` (the share of the
        crop's appearance the refined pose's render cannot explain under any light; where the
        weight is above 0 and there is a mask). With correspondences (and
        ``hypothesis_agreement > 0``) the best is the lowest loss
        discounted by the share of correspondences the refined pose explains; without, the
        lowest final loss, or, among the candidates within ``hypothesis_tolerance`` of it, the
        one whose render's edges agree best with the crop.
        The reported initial pose stays the initialiser's choice; the winning
        :class:`RefineResult` lists every candidate's initialiser, refined loss, refined pose,
        edge agreement (where it was needed) and the share of the initialiser's correspondences
        the refined pose explains (``agreement``, where there were correspondences) in
        ``info["hypotheses"]``. With ``hypothesis_stage="coarse"`` (and a refiner taking
        ``part``) the candidates are refined and ranked at the coarse stages only (the losses
        and poses in ``info["hypotheses"]`` are those of the coarse stages), and the winner
        alone goes on through the fine stage; its iterations and seconds count both, its
        ``initial_loss`` is that of the coarse stages. ``relit_weight`` replaces
        ``hypothesis_relit_weight`` where given.
        """
        cands = [init] + [a for a in init.alternatives if a.T_cam_obj is not None]
        coarse = len(cands) > 1 and self.settings.hypothesis_stage == "coarse" and accepts_keyword(self.refiner, "part")
        results, scores = [], []
        for c in cands:
            extra = self._match_kwargs(c)
            if coarse:
                extra["part"] = "coarse"
            r = self.refiner.refine(image, K, mask, c.T_cam_obj, **extra)
            results.append(r)
            score = {"initializer": c.name, "loss": None if not np.isfinite(r.loss) else float(r.loss)}
            if init.correspondences is not None:
                score["agreement"] = round(correspondence_agreement(r.T_cam_obj, K, *init.correspondences[:2],
                                                                    init.correspondences[2]), 4)
            if len(cands) > 1:
                score["T_cam_obj"] = np.round(r.T_cam_obj, 6).tolist()
            scores.append(score)
        losses = np.array([r.loss if np.isfinite(r.loss) else np.inf for r in results])
        w_relit = float(self.settings.hypothesis_relit_weight if relit_weight is None else relit_weight)
        if len(cands) > 1 and mask is not None and w_relit > 0:
            for i, r in enumerate(results):
                if np.isfinite(losses[i]):
                    relit = self._silhouette_scorer().relit(r.T_cam_obj, K, image, mask)
                    scores[i]["relit"] = round(float(relit), 4)
                    losses[i] *= 1.0 + w_relit * relit
        k = int(np.argmin(losses))
        if len(cands) > 1 and init.correspondences is not None and self.hypothesis_agreement > 0:
            agreement = np.array([s["agreement"] for s in scores])
            finite = np.isfinite(losses)  # inf * 0 (a failed refinement its correspondences all explain) is nan
            discounted = np.full(len(losses), np.inf)
            discounted[finite] = losses[finite] * (1.0 - self.hypothesis_agreement * agreement[finite])
            k = int(np.argmin(discounted))
        elif len(cands) > 1 and mask is not None and np.isfinite(losses[k]):
            near = [i for i in range(len(cands)) if losses[i] <= losses[k] * (1.0 + self.hypothesis_tolerance)]
            if len(near) > 1:
                for i in near:
                    scores[i]["edges"] = round(self._silhouette_scorer().orientation(results[i].T_cam_obj, K, image, mask), 4)
                k = max(near, key=lambda i: scores[i]["edges"])
        best = results[k]
        if coarse:
            fine = self.refiner.refine(image, K, mask, best.T_cam_obj, part="fine", **self._match_kwargs(cands[k]))
            best = _continues(fine, best)
        best.info = {**best.info, "from": cands[k].name}
        if len(cands) > 1:
            best.info = {**best.info, "hypotheses": scores}
        return best


def _continues(later: Any, earlier: Any) -> Any:
    """``later``, a refinement that started from ``earlier``'s pose, made to report both: the
    initial loss of ``earlier`` and the steps and seconds of the two together."""
    later.initial_loss = earlier.initial_loss
    later.iterations += earlier.iterations
    later.seconds += earlier.seconds
    return later
