"""Learned query segmentation and localisation with the object's CorrNet mask head."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from pgpose.config import cfg_field
from pgpose.correspondences.learned.model import CorrNetModel
from pgpose.correspondences.learned.network import DIVISOR
from pgpose.errors import ConfigError, PgposeError, ShapeError
from pgpose.geometry.camera import image_zoom
from pgpose.segmenters.grabcut import grabcut_refine


@dataclass
class LearnedSegmenterConfig:
    """Query segmentation and full-frame localisation by the object's CorrNet."""

    threshold: float = cfg_field(0.7, "object probability threshold (0.7 gave mask IoU 0.80-0.86 vs 0.74 at 0.5 on the demo objects)")
    scales: tuple[int, ...] = cfg_field((128, 256, 384), "longer side (pixels) of the full frame fed to the network")
    margin: float = cfg_field(1.25, "crop side around the coarse detection, as a multiple of its larger side")
    min_score: float = cfg_field(0.5, "a coarse detection needs this mean object probability")
    candidates: int = cfg_field(3, "coarse detections (the components with the most probability mass, over all "
                                   "scales, one per place) whose crops are segmented again where the image is a "
                                   "full frame (candidates_max_zoom, candidates_max_side); the one whose crop mask "
                                   "scores highest is the object (1, with cross_scale_candidates 0: the "
                                   "strongest detection alone)")
    cross_scale_candidates: int = cfg_field(3, "in a full frame, also try the detections that hold across scales: "
                                                   "the strongest by mass times the least mean probability the other "
                                                   "scales give their pixels (those not among the candidates "
                                                   "already; clutter the finer scales call object is weak at the "
                                                   "coarser ones; with more than one scale; 0: none)")
    candidates_max_zoom: float = cfg_field(0.55, "the image counts as a full frame, where more than one candidate "
                                                 "is tried, when its focal length per pixel of its longer side is "
                                                 "below this share of the reference frames' (their median, meta.json's "
                                                 "info.reference_zoom: the object then spans that much less of it "
                                                 "than of them; the synthetic test crops 0.64-1.59, their 960x720 "
                                                 "full frames 0.29-0.41; needs K and the record's reference camera; "
                                                 "0: never)")
    candidates_max_side: float = cfg_field(0.3, "the image counts as a full frame too when the strongest detection's "
                                                "box spans less than this share of its longer side (on the synthetic "
                                                "test crops 0.38-0.98, an occluded bottle the least; the object in "
                                                "their full frames 0.19-0.37; 1: always, 0: never); on a crop the "
                                                "object fills, the strongest detection is the object, and the others "
                                                "only cost (a surer part of it, or a patch beside it, can win)")
    grabcut: bool = cfg_field(True, "sharpen crop masks with GrabCut seeded by the probabilities "
                                    "(demo objects: mean mask IoU 0.67 -> 0.78)")
    grabcut_fg: float = cfg_field(0.95, "GrabCut seed: probabilities at or above this are certain object")
    grabcut_bg: float = cfg_field(0.1, "GrabCut seed: probabilities at or below this are certain background (0.3 -> "
                                       "0.1 lets GrabCut recover thin parts the network is unsure of, a mug's handle)")
    grabcut_agreement: float = cfg_field(0.5, "keep GrabCut's mask only if its IoU with the thresholded one reaches this")
    prior_weight: float = cfg_field(0.3, "weight of the localisation's full-frame probabilities, cut to the crop, "
                                         "averaged with the crop's own before thresholding (0: no blend; "
                                         "0 / 0.3 / 0.5: mean mask IoU 0.920 / 0.929 / 0.929 on the ablation "
                                         "objects, 0.896 / 0.926 / 0.929 held-out, 0.908 / 0.932 / 0.913 demo)")
    prior_band: float = cfg_field(0.05, "where a prior is given: farther than this (fraction of the crop side) from "
                                        "where the prior is over 0.5, a pixel's probability is at most the prior's, "
                                        "so a background blob that only the crop's own pass calls object is dropped "
                                        "(0: off)")
    prior_collapse: float = cfg_field(0.3, "where a prior is given and the crop's mask keeps less than this share of "
                                           "the prior's object pixels (the crop's own pass collapsed, as on a crop "
                                           "the object fills), the mask is cut from the prior alone (0: never; an "
                                           "occluded bottle's 155 px sliver, posed 9.6 m away, becomes its body; 0.5 "
                                           "also replaced good wedge masks)")
    detail_scale: int = cfg_field(2, "where the caller gives the crop's window at a higher resolution, GrabCut runs "
                                     "on it (probabilities upsampled, mask averaged back down): colour edges at "
                                     "this many times the working crop's resolution keep thin parts (1: off)")

    def check(self) -> None:
        """Raise :class:`ConfigError` for values that cannot work."""
        if self.candidates_max_zoom < 0.0 or not 0.0 <= self.candidates_max_side <= 1.0:
            raise ConfigError(f"learned query segmenter: need candidates_max_zoom >= 0 and candidates_max_side in "
                              f"[0, 1], got {self.candidates_max_zoom} and {self.candidates_max_side}")
        if self.cross_scale_candidates < 0:
            raise ConfigError(f"learned query segmenter: cross_scale_candidates must be >= 0, got "
                              f"{self.cross_scale_candidates}")
        if not 0.0 <= self.prior_weight <= 1.0:
            raise ConfigError(f"learned query segmenter: prior_weight must be in [0, 1], got {self.prior_weight}")
        if not 0.0 <= self.grabcut_bg < self.grabcut_fg <= 1.0:
            raise ConfigError(f"learned query segmenter: need 0 <= grabcut_bg < grabcut_fg <= 1, got "
                              f"{self.grabcut_bg} and {self.grabcut_fg}")
        if not 0.0 <= self.prior_collapse <= 1.0:
            raise ConfigError(f"learned query segmenter: prior_collapse must be in [0, 1], got {self.prior_collapse}")
        if self.prior_band < 0.0 or int(self.detail_scale) < 1:
            raise ConfigError(f"learned query segmenter: prior_band must be >= 0 and detail_scale >= 1, got "
                              f"{self.prior_band} and {self.detail_scale}")


def _check_image(image: np.ndarray, where: str) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ShapeError(f"{where}: expected an (H, W, 3) uint8 RGB image, got {image.shape} {image.dtype}")
    return image


def _components(binary: np.ndarray, prob: np.ndarray, k: int) -> list[tuple[np.ndarray, float, float]]:
    """The ``k`` connected components with the largest probability mass: ``(mask, mass, mean
    probability)`` each, largest first."""
    n, labels, _, _ = cv2.connectedComponentsWithStats(binary.astype(np.uint8), connectivity=8)
    if n <= 1:
        return []
    mass = np.bincount(labels.ravel(), weights=prob.ravel(), minlength=n)[1:]
    out = []
    for i in np.argsort(-mass, kind="stable")[:k]:
        comp = labels == i + 1
        out.append((comp, float(mass[i]), float(prob[comp].mean())))
    return out


def reference_zoom(record: Any) -> float | None:
    """How large the object appears in a record's reference frames: ``meta.json``'s
    ``info.reference_zoom`` (the median :func:`~pgpose.geometry.camera.image_zoom` over the
    frames, written at build time), or, in records built before it, the zoom of the first frame's
    K and size; None where the meta has neither."""
    meta = getattr(record, "meta", None)
    info = getattr(meta, "info", None) or {}
    zoom = info.get("reference_zoom")
    if isinstance(zoom, (int, float)) and not isinstance(zoom, bool) and np.isfinite(zoom) and zoom > 0:
        return float(zoom)
    size = info.get("image_size")
    K = getattr(meta, "intrinsics", None)
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        return None
    if K is None or min(w, h) <= 0:
        return None
    return image_zoom(K, (w, h))


@dataclass
class _Detection:
    """A coarse detection: a connected component of one scale's thresholded probabilities."""

    strength: float  # probability mass (in frame pixels) times mean probability
    box: tuple[float, float, float, float]  # in the frame's pixels
    prob: np.ndarray  # (h, w) probabilities of its scale
    rank: int  # its place among its scale's components
    comp: np.ndarray  # (h, w) bool, the component
    scale: int  # index of its scale
    cross: float = 0.0  # strength times the least support the other scales give it

    def entry(self) -> tuple[float, tuple[float, float, float, float], np.ndarray]:
        return self.strength, self.box, self.prob


def _cross_strengths(found: list[_Detection], probs: list[np.ndarray]) -> None:
    """Set each detection's ``cross``: its strength times the least, over the other scales, of
    their mean object probability over its component (each scale's probabilities resized once to
    the grid of every other scale)."""
    on_grid = {(i, j): cv2.resize(q.astype(np.float32), probs[i].shape[::-1], interpolation=cv2.INTER_LINEAR)
               for i in range(len(probs)) for j, q in enumerate(probs) if i != j}
    for c in found:
        c.cross = c.strength * min(float(on_grid[c.scale, j][c.comp].mean()) for j in range(len(probs)) if j != c.scale)


def _one_per_place(found: list[_Detection]) -> list[_Detection]:
    """Of the detections whose boxes overlap (IoU >= 0.5), the first alone."""
    kept: list[_Detection] = []
    for c in found:
        if all(_box_iou(c.box, k.box) < 0.5 for k in kept):
            kept.append(c)
    return kept


def _box_iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _largest_component(binary: np.ndarray, prob: np.ndarray) -> tuple[np.ndarray | None, float]:
    """Mask of the connected component with the largest probability mass, and its mean probability."""
    comps = _components(binary, prob, 1)
    return (comps[0][0], comps[0][2]) if comps else (None, 0.0)


class LearnedSegmenter:
    """Segments and localises the object a record was built for.

    Usage: ``seg = LearnedSegmenter(); seg.attach(record); mask, score = seg.segment(crop)``
    or ``bbox, score = seg.localize(full_frame)``.

    Args:
        cfg: thresholds and scales.
    """

    def __init__(self, cfg: LearnedSegmenterConfig | None = None) -> None:
        self.cfg = cfg or LearnedSegmenterConfig()
        self.cfg.check()
        self.model: CorrNetModel | None = None
        self.reference_zoom: float | None = None

    def attach(self, record: Any) -> None:
        """Load the record's CorrNet, and note its reference frames' zoom (focal length per pixel
        of the longer side) where the record has their K and size.

        Raises:
            RecordError: the record was built without the correspondence network.
        """
        self.model = CorrNetModel.from_record(record)
        self.reference_zoom = reference_zoom(record)

    def _model(self) -> CorrNetModel:
        if self.model is None:
            raise PgposeError("LearnedSegmenter: call attach(record) first")
        return self.model

    def segment(self, image: np.ndarray, prior: np.ndarray | None = None,
                detail: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Object mask of a crop around the object.

        Args:
            image: (H, W, 3) uint8 RGB crop.
            prior: (H, W) object probabilities of the crop from elsewhere (the localisation's
                full-frame pass), blended in with ``cfg.prior_weight``, bounding the
                probabilities far from its object (``cfg.prior_band``) and standing in for
                them where the crop's mask collapses (``cfg.prior_collapse``).
            detail: (s H, s W, 3) uint8 RGB, the same window at ``s > 1`` times the resolution;
                GrabCut then runs on it (``cfg.detail_scale``; ignored when that is 1).

        Returns:
            ``(mask (H, W) bool, score)``; the score is the mean object probability inside the
            mask (0 when the mask is empty).

        Raises:
            ShapeError: a prior or detail image whose shape does not fit the crop.
        """
        image = _check_image(image, "LearnedSegmenter.segment")
        pred = self._model().predict(image)
        H, W = image.shape[:2]
        prob = cv2.resize(pred.prob.astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
        if prior is not None:
            prior = np.asarray(prior, np.float32)
            prob = self._with_prior(prob, prior)
        mask = self._cut(image, prob, detail)
        if prior is not None and self.cfg.prior_collapse > 0:
            seen = int((prior > self.cfg.threshold).sum())
            if seen and mask.sum() < self.cfg.prior_collapse * seen:
                prob = prior
                mask = self._cut(image, prob, detail)
        return mask, float(prob[mask].mean()) if mask.any() else 0.0

    def _cut(self, image: np.ndarray, prob: np.ndarray, detail: np.ndarray | None) -> np.ndarray:
        """The thresholded probabilities, sharpened by GrabCut (``cfg.grabcut``)."""
        mask = prob > self.cfg.threshold
        if self.cfg.grabcut and mask.any():
            mask = self._grabcut(image, prob, detail if self.cfg.detail_scale > 1 else None)
        return mask

    def _with_prior(self, prob: np.ndarray, prior: np.ndarray) -> np.ndarray:
        """The crop's probabilities blended with a prior's and bounded by it far from its object."""
        H, W = prob.shape
        if prior.shape != (H, W):
            raise ShapeError(f"LearnedSegmenter.segment: prior of shape {prior.shape}, expected {(H, W)}")
        if self.cfg.prior_weight > 0:
            prob = (1.0 - self.cfg.prior_weight) * prob + self.cfg.prior_weight * prior
        support = prior > 0.5
        if self.cfg.prior_band > 0 and support.any():
            far = cv2.distanceTransform((~support).astype(np.uint8), cv2.DIST_L2, 3) > self.cfg.prior_band * max(H, W)
            prob = np.where(far, np.minimum(prob, prior), prob)
        return prob

    def _grabcut(self, image: np.ndarray, prob: np.ndarray, detail: np.ndarray | None) -> np.ndarray:
        """GrabCut of the probabilities on the crop, or on ``detail`` and averaged back down."""
        cfg = self.cfg
        if detail is None:
            return grabcut_refine(image, prob, cfg.threshold, cfg.grabcut_fg, cfg.grabcut_bg,
                                  min_agreement=cfg.grabcut_agreement)[0]
        detail = _check_image(detail, "LearnedSegmenter.segment: detail")
        H, W = prob.shape
        h2, w2 = detail.shape[:2]
        s = h2 / H
        if h2 <= H or abs(w2 * H - h2 * W) > max(H, W):
            raise ShapeError(f"LearnedSegmenter.segment: detail of shape {detail.shape[:2]} is not the crop's "
                             f"{(H, W)} at a higher resolution")
        prob2 = cv2.resize(prob, (w2, h2), interpolation=cv2.INTER_LINEAR)
        mask2, _ = grabcut_refine(detail, prob2, cfg.threshold, cfg.grabcut_fg, cfg.grabcut_bg,
                                  ring=int(round(2 * s)), min_agreement=cfg.grabcut_agreement)
        return cv2.resize(mask2.astype(np.float32), (W, H), interpolation=cv2.INTER_AREA) > 0.5

    def localize(self, image: np.ndarray, K: np.ndarray | None = None) -> tuple[tuple[float, float, float, float], float]:
        """Bounding box of the object in a full camera frame (see :meth:`localize_map`)."""
        bbox, score, _ = self.localize_map(image, K)
        return bbox, score

    def localize_map(self, image: np.ndarray, K: np.ndarray | None = None,
                     ) -> tuple[tuple[float, float, float, float], float, np.ndarray | None]:
        """Bounding box of the object in a full camera frame.

        The network runs on the downscaled frame at each of ``cfg.scales``; the connected
        component with the most probability mass (over all scales) gives a coarse box, and the
        square crop around it is segmented again at the network's resolution for the final box,
        with that scale's probabilities blended in (``cfg.prior_weight``). Where the object is
        small in the frame (a full camera frame, see :meth:`is_full_frame`), the ``cfg.candidates``
        strongest detections, and the ``cfg.cross_scale_candidates`` strongest of those the other
        scales see too (mass times the least mean probability another scale gives the
        component's pixels), are each segmented so, and the surest crop mask wins: over a
        cluttered background the strongest detection can be a patch of it, which the network
        calls object at one scale and not at another. A crop that tight
        frames the object larger than the network's training crops do (the object's box
        filling 50-90 % of the side), and on such crops the mask can collapse to a part of the
        object (an occluded bottle: only its base), where the coarser pass saw the whole; the
        pose pipeline blends the same probabilities into its working crop's mask.

        Args:
            image: (H, W, 3) uint8 RGB frame.
            K: (3, 3) intrinsics of ``image``, when known (tells a full frame from a crop).

        Returns:
            ``((x0, y0, x1, y1), score, prob)``: the box in the frame's pixel coordinates (edges,
            continuous convention; score 0 and the whole frame when nothing is found) and the
            (H, W) float32 object probabilities of the scale that found it (None when nothing was).
        """
        image = _check_image(image, "LearnedSegmenter.localize")
        H, W = image.shape[:2]
        found, full_frame = self._detect(image, K)
        if not found:
            return (0.0, 0.0, float(W), float(H)), 0.0, None
        best = None
        for c in self._tried(found, full_frame):
            box, prob = c.box, c.prob
            out = self._refine_box(image, box, prob)
            if best is None or out[1] > best[1]:
                best = out
        return best

    def is_full_frame(self, size: tuple[int, int], K: np.ndarray | None, strongest: tuple[float, ...] | None) -> bool:
        """Whether an image is a full camera frame, in which the object is small and the strongest
        detection may be clutter, rather than a crop the object fills.

        Either the image's :func:`image_zoom` is below ``cfg.candidates_max_zoom`` times the
        reference frames' (the object spans that much less of it than of them), or the strongest
        detection's box spans less than ``cfg.candidates_max_side`` of its longer side, or there
        is none.

        Args:
            size: (w, h) of the image.
            K: (3, 3) intrinsics of the image, or None (then only the detection tells).
            strongest: the strongest detection's ``(x0, y0, x1, y1)``, or None.
        """
        if strongest is None:
            return True
        if K is not None and self.reference_zoom and image_zoom(K, size) < self.cfg.candidates_max_zoom * self.reference_zoom:
            return True
        x0, y0, x1, y1 = strongest
        return max(x1 - x0, y1 - y0) / max(size) < self.cfg.candidates_max_side

    def detections(self, image: np.ndarray, K: np.ndarray | None = None,
                   ) -> tuple[list[tuple[float, tuple[float, float, float, float], np.ndarray]], bool]:
        """Coarse detections in a frame, strongest first, one per place, and whether the frame is
        a full one (the object small in it) rather than a crop the object fills.

        At each of ``cfg.scales`` the ``cfg.candidates + cfg.cross_scale_candidates`` connected
        components of the thresholded probabilities with the most mass, those whose mean
        probability reaches ``cfg.min_score``;
        over all scales, sorted by mass times mean probability, and of the boxes that overlap
        (IoU >= 0.5) the strongest alone. In a full frame (:meth:`is_full_frame`, the strongest
        of the scales' first components telling by its size) all are kept; on a crop only the
        scales' first components, as with one candidate.

        Args:
            image: (H, W, 3) uint8 RGB frame.
            K: (3, 3) intrinsics of ``image``, when known.

        Returns:
            ``[(strength, (x0, y0, x1, y1), prob), ...]``, each detection's box in the frame's
            pixels and the (h, w) object probabilities of the scale that found it; and the
            full-frame flag.
        """
        found, full_frame = self._detect(image, K)
        return [c.entry() for c in _one_per_place(found)], full_frame

    def _detect(self, image: np.ndarray, K: np.ndarray | None) -> tuple[list[_Detection], bool]:
        """Every scale's coarse detections, strongest first (each with its strength across the
        scales in a full frame), and the full-frame flag; on a crop only the scales' first."""
        model = self._model()
        H, W = image.shape[:2]
        found: list[_Detection] = []
        probs: list[np.ndarray] = []
        n = max(1, self.cfg.candidates) + self.cfg.cross_scale_candidates  # components per scale
        for side in self.cfg.scales:
            s = side / max(H, W)
            w = max(DIVISOR, int(round(W * s / DIVISOR)) * DIVISOR)
            h = max(DIVISOR, int(round(H * s / DIVISOR)) * DIVISOR)
            pred = model.predict(image, (w, h))
            probs.append(pred.prob)
            gx, gy = W / pred.prob.shape[1], H / pred.prob.shape[0]
            for rank, (comp, mass, score) in enumerate(_components(pred.prob > self.cfg.threshold, pred.prob, n)):
                if score < self.cfg.min_score:
                    continue
                ii, jj = np.nonzero(comp)
                box = (jj.min() * gx, ii.min() * gy, (jj.max() + 1) * gx, (ii.max() + 1) * gy)
                found.append(_Detection(mass * gx * gy * score, box, pred.prob, rank, comp, len(probs) - 1))
        found.sort(key=lambda c: -c.strength)  # stable: a tie keeps the coarser scale first
        first = [c for c in found if c.rank == 0]
        full_frame = self.is_full_frame((W, H), K, first[0].box if first else None)
        if not full_frame:
            return first, False
        if self.cfg.cross_scale_candidates > 0 and len(probs) > 1:
            _cross_strengths(found, probs)
        return found, True

    def _tried(self, found: list[_Detection], full_frame: bool) -> list[_Detection]:
        """The detections whose crops are segmented again: on a crop the strongest; in a full
        frame the ``cfg.candidates`` strongest, then the ``cfg.cross_scale_candidates`` strongest
        across scales (with more than one scale) that are not in the same place as one of those."""
        kept = _one_per_place(found)
        if not full_frame:
            return kept[:1]
        tried = kept[:max(1, self.cfg.candidates)]
        if self.cfg.cross_scale_candidates > 0 and len(self.cfg.scales) > 1:
            for c in _one_per_place(sorted(found, key=lambda c: -c.cross))[:self.cfg.cross_scale_candidates]:
                if all(_box_iou(c.box, t.box) < 0.5 for t in tried):
                    tried.append(c)
        return tried

    def _refine_box(self, image: np.ndarray, box: tuple[float, float, float, float], prob: np.ndarray,
                    ) -> tuple[tuple[float, float, float, float], float, np.ndarray]:
        """A coarse detection's square crop segmented again at the network's resolution: the
        final box, the crop mask's score (its mean object probability) and the frame-sized
        probabilities of the detection's scale."""
        H, W = image.shape[:2]
        x0, y0, x1, y1 = box
        full = cv2.resize(prob.astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
        side = max(x1 - x0, y1 - y0) * self.cfg.margin
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        X0, Y0 = int(np.floor(cx - side / 2)), int(np.floor(cy - side / 2))
        S = max(int(np.ceil(side)), 8)
        crop = np.zeros((S, S, 3), np.uint8)
        sx0, sy0, sx1, sy1 = max(X0, 0), max(Y0, 0), min(X0 + S, W), min(Y0 + S, H)
        crop[sy0 - Y0:sy1 - Y0, sx0 - X0:sx1 - X0] = image[sy0:sy1, sx0:sx1]
        prior = np.zeros((S, S), np.float32)
        prior[sy0 - Y0:sy1 - Y0, sx0 - X0:sx1 - X0] = full[sy0:sy1, sx0:sx1]
        mask, score = self.segment(crop, prior)
        mask[:sy0 - Y0] = False
        mask[sy1 - Y0:] = False
        mask[:, :sx0 - X0] = False
        mask[:, sx1 - X0:] = False
        comp, _ = _largest_component(mask, mask.astype(np.float32))
        if comp is None:
            return (float(x0), float(y0), float(x1), float(y1)), 0.0, full
        ii, jj = np.nonzero(comp)
        return (float(X0 + jj.min()), float(Y0 + ii.min()), float(X0 + jj.max() + 1), float(Y0 + ii.max() + 1)), score, full
