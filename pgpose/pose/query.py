"""Locating the object in a query image: given masks, the learned segmenter, or nothing.

Query segmenters (``query_segmenter`` of :class:`~pgpose.pose.PosePipeline`):

* ``dataset``: the caller passes the mask (from the dataset or ``--mask-dir``); without one
  the whole image is used and the status says so;
* ``learned``: the record's CorrNet (built by the ``corrnet`` stage) localises the object in the
  full frame, then segments the square crop around it. A record without the network, or a
  checkout without the module, falls back to ``dataset`` behaviour with a note;
* ``none``: never segment; the whole image is the crop and there is no mask.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pgpose.errors import ConfigError, PgposeError

#: Names accepted as ``query_segmenter``.
QUERY_SEGMENTERS = ("dataset", "learned", "none")

#: Record extra holding the learned network.
CORRNET_FILE = "corrnet.pt"


@dataclass
class Localisation:
    """Where the object is in a query image.

    Attributes:
        bbox: ``(x0, y0, x1, y1)`` box of the object (continuous pixel edges), or None: use the
            whole image.
        mask: (H, W) bool mask of the object in the image, or None.
        score: confidence of the segmenter (1 for a given mask).
        note: how it was obtained, or why not.
        prob: (H, W) float32 object probabilities of the image from the localisation, or None.
    """

    bbox: tuple[float, float, float, float] | None
    mask: np.ndarray | None
    score: float
    note: str
    prob: np.ndarray | None = None


class QueryLocator:
    """Finds the object in query images with the chosen query segmenter.

    Args:
        record: the object record.
        name: one of :data:`QUERY_SEGMENTERS`.
        cfg: :class:`~pgpose.correspondences.learned.LearnedSegmenterConfig` of the learned
            segmenter (default: its defaults).

    Raises:
        ConfigError: unknown ``name``.
    """

    def __init__(self, record: Any, name: str = "learned", cfg: Any = None) -> None:
        if name not in QUERY_SEGMENTERS:
            raise ConfigError(f"unknown query segmenter {name!r}; known: {', '.join(QUERY_SEGMENTERS)}")
        self.name = name
        self.segmenter: Any = None
        self.unavailable: str | None = None
        if name == "learned":
            self.segmenter, self.unavailable = _learned_segmenter(record, cfg)

    def can_segment(self) -> bool:
        """Whether a learned segmenter is available (:meth:`segment_crop` works)."""
        return self.segmenter is not None

    def locate(self, image: np.ndarray, K: np.ndarray | None = None) -> Localisation:
        """Box of the object in a full image (without a given mask); ``K``: the image's (3, 3)
        intrinsics, which tell a full camera frame from a crop."""
        if self.segmenter is None:
            why = self.unavailable or ("no mask given" if self.name == "dataset" else "segmentation disabled")
            return Localisation(None, None, 0.0, f"{why}: the whole image is used, without a mask")
        bbox, score, prob = self.segmenter.localize_map(image, K)
        if score <= 0.0:
            return Localisation(None, None, 0.0, "learned segmenter: object not found in the image")
        return Localisation(bbox, None, float(score), f"learned segmenter: localised with score {score:.2f}", prob)

    def segment_crop(self, crop: np.ndarray, prior: np.ndarray | None = None,
                     detail: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Mask of the object in a working crop (learned segmenter only); ``prior``: the
        localisation's probabilities cut to the crop (see ``LearnedSegmenterConfig.prior_weight``
        and ``prior_band``); ``detail``: the crop's window at a higher resolution, for GrabCut
        (``LearnedSegmenterConfig.detail_scale``)."""
        if self.segmenter is None:
            raise PgposeError("QueryLocator.segment_crop: no segmenter available")
        mask, score = self.segmenter.segment(crop, prior, detail)
        return np.asarray(mask, bool), float(score)


def _learned_segmenter(record: Any, cfg: Any = None) -> tuple[Any, str | None]:
    """The record's learned segmenter, or None and why it is unavailable."""
    if CORRNET_FILE not in record.extra_names():
        return None, f"record {record.path} has no trained segmenter ({CORRNET_FILE}; rebuild with the corrnet stage)"
    try:
        from pgpose.correspondences.learned import LearnedSegmenter
    except ImportError as e:
        return None, f"learned segmenter unavailable ({e})"
    seg = LearnedSegmenter(cfg)
    try:
        seg.attach(record)
    except PgposeError as e:
        return None, f"learned segmenter unavailable: {e}"
    return seg, None
