"""Candidates of the pipeline's wide search: retrieval's poses far from a doubtful refined pose.

Where a refined pose fits its crop poorly (low silhouette IoU, or a render whose shading the
crop contradicts under every light), the initial hypotheses may all have been wrong: the PnP
pose, the retrieval pose and their near-symmetric turns lie in one or two basins. The wide
search (``PosePipeline``, ``pipeline.wide_search``) refines the best retrieval matches that
lie in other basins and keeps one only where it explains the crop clearly better; this module
picks those matches.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from pgpose.eval.metrics import re
from pgpose.initializers.base import InitResult
from pgpose.initializers.retrieval import RetrievalConfig, RetrievalInitializer


def distinct_poses(poses: Sequence[np.ndarray], avoid: Sequence[np.ndarray], min_deg: float, k: int) -> list[int]:
    """Indices of the first ``k`` of ``poses`` (best first) whose rotation is at least ``min_deg``
    from every pose in ``avoid`` and from every pose picked before it.

    Shape:
        poses: each (4, 4); avoid: each (4, 4)
    """
    picked: list[int] = []
    for i, T in enumerate(poses):
        if len(picked) >= k:
            break
        others = [*avoid, *(poses[j] for j in picked)]
        if all(re(T[:3, :3], A[:3, :3]) >= min_deg for A in others):
            picked.append(i)
    return picked


class WideCandidates:
    """Retrieval matches for the wide search: the best ``pool`` (template, in-plane angle) pairs
    of a query crop, thinned to ``k`` that lie ``min_deg`` apart and away from given poses.

    Args:
        templates: the record's :class:`~pgpose.templates.TemplateSet` (shared with the
            initialiser's retrieval, so nothing is rendered twice).
        pool: matches drawn from the retrieval search (its ``candidates``).
        k: at most this many returned.
        min_deg: least rotation between two returned poses and from an avoided one.
        retrieval: settings of the retrieval search (its ``candidates`` and ``alternatives``
            are replaced by ``pool``).
    """

    def __init__(self, templates: object, pool: int = 48, k: int = 8, min_deg: float = 25.0,
                 retrieval: RetrievalConfig | None = None) -> None:
        base = retrieval or RetrievalConfig()
        cfg = dataclasses.replace(base, candidates=int(pool), alternatives=max(0, int(pool) - 1))
        self.search = RetrievalInitializer(cfg)
        self.search.attach_templates(templates)  # type: ignore[arg-type]
        self.k = int(k)
        self.min_deg = float(min_deg)

    def __call__(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray, avoid: Sequence[np.ndarray]) -> list[InitResult]:
        """Up to ``k`` retrieval poses of the crop, best match first, ``min_deg`` from ``avoid``.

        Shape:
            image (H, W, 3) uint8, K (3, 3), mask (H, W) bool, avoid: each (4, 4)
        """
        best = self.search.initialize(image, K, mask)
        if best.T_cam_obj is None:
            return []
        found = [best, *best.alternatives]
        best.alternatives = []
        keep = distinct_poses([r.T_cam_obj for r in found], avoid, self.min_deg, self.k)
        return [found[i] for i in keep]
