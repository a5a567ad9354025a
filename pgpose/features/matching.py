"""Descriptor matching: FLANN nearest neighbours with Lowe's ratio test.

Real-valued descriptors use FLANN randomised KD-trees (L2 distance), binary descriptors FLANN
LSH (Hamming distance). FLANN draws its random trees / hash functions from OpenCV's RNG, so the
RNG is seeded (``cv2.setRNGSeed(seed)``, which resets the calling thread's OpenCV RNG) right
before each index is built: the same inputs and seed give the same matches. Small reference sets
(fewer than ``exact_below`` descriptors) are matched exactly by brute force, which is both
cheaper and free of approximation there.
"""

from __future__ import annotations

import cv2
import numpy as np

from pgpose.errors import ShapeError

#: FLANN index ids (flann/defines.h).
_FLANN_KDTREE = 1
_FLANN_LSH = 6


def _check_desc(desc: np.ndarray, binary: bool, where: str) -> np.ndarray:
    desc = np.asarray(desc)
    if desc.ndim != 2:
        raise ShapeError(f"match_descriptors: {where} must be (N, D), got shape {desc.shape}")
    if binary:
        if desc.dtype != np.uint8:
            raise ShapeError(f"match_descriptors: binary {where} must be uint8 packed bits, got {desc.dtype}")
        return np.ascontiguousarray(desc)
    if not np.issubdtype(desc.dtype, np.floating):
        raise ShapeError(
            f"match_descriptors: {where} has dtype {desc.dtype}; pass binary=True for uint8 binary descriptors"
        )
    return np.ascontiguousarray(desc, dtype=np.float32)


def knn_descriptors(
    query: np.ndarray,
    ref: np.ndarray,
    k: int,
    *,
    binary: bool,
    exact_below: int = 256,
    trees: int = 4,
    checks: int = 64,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest reference descriptors of every query descriptor.

    Args:
        query: (Nq, D) descriptors (float32, or uint8 when ``binary``).
        ref: (Nr, D) descriptors of the same type, Nr >= 1.
        k: number of neighbours.
        binary: Hamming distance on packed bits (FLANN LSH) instead of L2 (FLANN KD-tree).
        exact_below: use exact brute-force search when Nr is below this.
        trees: number of randomised KD-trees (float descriptors).
        checks: leaves FLANN visits per query (higher: more exact, slower).
        seed: seed of OpenCV's RNG used to build the FLANN index.

    Returns:
        ``(index, dist)``: (Nq, k) int64 reference indices (-1 where fewer than k were found)
        and (Nq, k) float32 distances (inf where missing), nearest first.
    """
    nq = query.shape[0]
    index = np.full((nq, k), -1, dtype=np.int64)
    dist = np.full((nq, k), np.inf, dtype=np.float32)
    if nq == 0 or ref.shape[0] == 0:
        return index, dist
    if ref.shape[0] < exact_below:
        matcher = cv2.BFMatcher(cv2.NORM_HAMMING if binary else cv2.NORM_L2)
    else:
        cv2.setRNGSeed(seed)
        if binary:
            params = dict(algorithm=_FLANN_LSH, table_number=6, key_size=12, multi_probe_level=1)
        else:
            params = dict(algorithm=_FLANN_KDTREE, trees=trees)
        matcher = cv2.FlannBasedMatcher(params, dict(checks=checks))
    for qi, row in enumerate(matcher.knnMatch(query, ref, k=min(k, ref.shape[0]))):
        for j, m in enumerate(row[:k]):
            index[qi, j] = m.trainIdx
            dist[qi, j] = m.distance
    return index, dist


def match_descriptors(
    query_desc: np.ndarray,
    ref_desc: np.ndarray,
    *,
    binary: bool,
    ratio: float = 0.8,
    cross_check: bool = False,
    exact_below: int = 256,
    trees: int = 4,
    checks: int = 64,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Match query descriptors to reference descriptors with Lowe's ratio test.

    A query descriptor is matched to its nearest reference descriptor when that distance is
    below ``ratio`` times the distance to the second nearest; with fewer than two reference
    descriptors no match can pass the test and the result is empty. With ``cross_check`` a
    match is also kept only if the query descriptor is the nearest query to its reference.

    Args:
        query_desc: (Nq, D) query descriptors (float, or uint8 packed bits when ``binary``).
        ref_desc: (Nr, D) reference descriptors of the same type and width.
        binary: Hamming distance (FLANN LSH) instead of L2 (FLANN KD-tree).
        ratio: Lowe's ratio threshold in (0, 1].
        cross_check: additionally require mutual nearest neighbours.
        exact_below: brute-force (exact) search when fewer reference descriptors than this.
        trees: number of FLANN randomised KD-trees.
        checks: FLANN leaves visited per query.
        seed: seed of the FLANN index (results are reproducible for a fixed seed).

    Returns:
        ``(pairs, dist)``: (M, 2) int64 ``(query_index, ref_index)`` sorted by query index, and
        (M,) float32 descriptor distances (L2, or Hamming bit counts for binary descriptors).

    Raises:
        ShapeError: descriptors are not 2-D, their widths differ, their dtype does not match
            ``binary``, or ``ratio`` is outside (0, 1].
    """
    query = _check_desc(query_desc, binary, "query_desc")
    ref = _check_desc(ref_desc, binary, "ref_desc")
    if query.shape[1] != ref.shape[1]:
        raise ShapeError(
            f"match_descriptors: descriptor widths differ: query D={query.shape[1]}, ref D={ref.shape[1]}"
        )
    if not 0.0 < ratio <= 1.0:
        raise ShapeError(f"match_descriptors: ratio must be in (0, 1], got {ratio}")
    empty = np.zeros((0, 2), dtype=np.int64), np.zeros((0,), dtype=np.float32)
    if query.shape[0] == 0 or ref.shape[0] < 2:
        return empty
    opts = dict(binary=binary, exact_below=exact_below, trees=trees, checks=checks, seed=seed)
    index, dist = knn_descriptors(query, ref, 2, **opts)
    ok = (index[:, 1] >= 0) & (dist[:, 0] < ratio * dist[:, 1])
    qi = np.nonzero(ok)[0]
    ri = index[qi, 0]
    if cross_check and qi.size:
        back, _ = knn_descriptors(ref[ri], query, 1, **opts)
        mutual = back[:, 0] == qi
        qi, ri = qi[mutual], ri[mutual]
    if qi.size == 0:
        return empty
    return np.stack((qi, ri), axis=1).astype(np.int64), dist[qi, 0].astype(np.float32)
