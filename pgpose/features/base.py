"""Keypoints and the common interface of keypoint/descriptor extractors (kind ``feature``).

Pixel convention: pgpose uses *continuous* image coordinates in which pixel ``(row i, col j)``
covers ``[j, j+1) x [i, i+1)`` and has its centre at ``(x, y) = (j + 0.5, i + 0.5)``; this is
the convention in which the intrinsics ``K`` project points (DESIGN.md §3). OpenCV reports
keypoints with the centre of pixel ``(i, j)`` at ``(j, i)``, so OpenCV coordinates are shifted by
``+0.5`` when they are wrapped in :class:`Keypoints`. The pixel that holds a keypoint is
``(floor(y), floor(x))``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pgpose.errors import ShapeError

#: Offset added to OpenCV keypoint coordinates to obtain pgpose continuous coordinates.
OPENCV_TO_CONTINUOUS = 0.5


@dataclass
class Keypoints:
    """Keypoints of one image with their descriptors and detection scores.

    Attributes:
        xy: (N, 2) float32 keypoint positions ``(x, y)`` in continuous pixel coordinates
            (pixel ``(i, j)`` has centre ``(j + 0.5, i + 0.5)``, see the module docstring).
        desc: (N, D) descriptors; float32 for real-valued descriptors (SIFT, SuperPoint),
            uint8 bytes of packed bits for binary descriptors (ORB, AKAZE/MLDB).
        scores: (N,) float32 detector responses; higher is stronger.
    """

    xy: np.ndarray
    desc: np.ndarray
    scores: np.ndarray

    def __post_init__(self) -> None:
        self.xy = np.ascontiguousarray(self.xy, dtype=np.float32)
        self.scores = np.ascontiguousarray(self.scores, dtype=np.float32)
        if self.xy.ndim != 2 or self.xy.shape[1] != 2:
            raise ShapeError(f"Keypoints.xy: expected shape (N, 2), got {self.xy.shape}")
        n = self.xy.shape[0]
        if self.desc.ndim != 2 or self.desc.shape[0] != n:
            raise ShapeError(f"Keypoints.desc: expected shape ({n}, D), got {self.desc.shape}")
        if self.desc.dtype not in (np.float32, np.uint8):
            raise ShapeError(f"Keypoints.desc: expected float32 or uint8, got {self.desc.dtype}")
        if self.scores.shape != (n,):
            raise ShapeError(f"Keypoints.scores: expected shape ({n},), got {self.scores.shape}")

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    @property
    def binary(self) -> bool:
        """Whether the descriptors are packed binary strings (uint8)."""
        return self.desc.dtype == np.uint8

    @classmethod
    def empty(cls, dim: int, binary: bool) -> Keypoints:
        """No keypoints, with descriptors of width ``dim`` (uint8 if ``binary`` else float32)."""
        dtype = np.uint8 if binary else np.float32
        return cls(np.zeros((0, 2), np.float32), np.zeros((0, dim), dtype), np.zeros((0,), np.float32))

    def subset(self, index: np.ndarray) -> Keypoints:
        """The keypoints selected by an integer or boolean ``index`` (order kept)."""
        return Keypoints(self.xy[index], self.desc[index], self.scores[index])

    def pixels(self) -> np.ndarray:
        """(N, 2) int64 ``(row, col)`` of the pixel holding each keypoint."""
        return np.floor(self.xy[:, ::-1]).astype(np.int64)


def check_image(image: np.ndarray, where: str) -> np.ndarray:
    """Validate an (H, W, 3) uint8 RGB image.

    Raises:
        ShapeError: wrong shape or dtype.
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise ShapeError(f"{where}: expected an (H, W, 3) RGB image, got shape {image.shape}")
    if image.dtype != np.uint8:
        raise ShapeError(f"{where}: expected a uint8 image, got {image.dtype}")
    return image


def check_mask(mask: np.ndarray | None, size: tuple[int, int], where: str) -> np.ndarray | None:
    """Validate an optional (H, W) mask of the image size and return it as bool.

    Raises:
        ShapeError: the mask is not 2-D or its size differs from ``size`` = (H, W).
    """
    if mask is None:
        return None
    mask = np.asarray(mask)
    if mask.shape != tuple(size):
        raise ShapeError(f"{where}: mask of shape {mask.shape} does not match the image size {tuple(size)}")
    return mask.astype(bool, copy=False)


def from_opencv(
    keypoints: Sequence[cv2.KeyPoint], desc: np.ndarray | None, dim: int, binary: bool
) -> Keypoints:
    """Wrap OpenCV keypoints and descriptors, shifting coordinates by +0.5 (module docstring).

    Args:
        keypoints: N OpenCV keypoints (``pt`` in OpenCV pixel-centre coordinates).
        desc: (N, dim) descriptors as returned by OpenCV, or None when N is 0.
        dim: descriptor width, used for the empty case.
        binary: whether the descriptors are packed binary strings.

    Returns:
        Keypoints with ``scores`` taken from ``KeyPoint.response``.
    """
    if len(keypoints) == 0 or desc is None:
        return Keypoints.empty(dim, binary)
    xy = np.array([kp.pt for kp in keypoints], dtype=np.float32) + OPENCV_TO_CONTINUOUS
    scores = np.array([kp.response for kp in keypoints], dtype=np.float32)
    return Keypoints(xy, np.ascontiguousarray(desc, dtype=np.uint8 if binary else np.float32), scores)


class FeatureExtractor(ABC):
    """Base class of keypoint/descriptor extractors (the ``feature`` component interface).

    Subclasses implement :meth:`_detect`; :meth:`extract` validates the inputs, drops keypoints
    outside the mask, orders keypoints by decreasing score (ties broken by position so the
    result is deterministic) and keeps at most ``max_keypoints``.

    Attributes:
        name: the registry name of the extractor.
        binary: True when descriptors are packed binary strings matched with Hamming distance.
        descriptor_dim: D, the width of ``Keypoints.desc``.
        max_keypoints: the most keypoints :meth:`extract` returns (0: no limit).
    """

    name: str = ""
    binary: bool = False
    descriptor_dim: int = 0
    max_keypoints: int = 0

    def extract(self, image: np.ndarray, mask: np.ndarray | None = None) -> Keypoints:
        """Detect keypoints and compute their descriptors.

        Args:
            image: (H, W, 3) uint8 RGB image.
            mask: optional (H, W) bool mask; keypoints are returned only where it is True.

        Returns:
            Keypoints with ``xy`` (N, 2) in continuous pixel coordinates, ``desc`` (N, D) and
            ``scores`` (N,), N <= ``max_keypoints``, sorted by decreasing score.

        Raises:
            ShapeError: the image is not (H, W, 3) uint8 or the mask size differs.
        """
        where = f"feature {self.name!r}"
        image = check_image(image, where)
        mask = check_mask(mask, image.shape[:2], where)
        if mask is not None and not mask.any():
            return Keypoints.empty(self.descriptor_dim, self.binary)
        kps = self._detect(image, mask)
        h, w = image.shape[:2]
        px = kps.pixels()
        keep = (px[:, 0] >= 0) & (px[:, 0] < h) & (px[:, 1] >= 0) & (px[:, 1] < w)
        if mask is not None:
            keep[keep] = mask[px[keep, 0], px[keep, 1]]
        kps = kps.subset(keep)
        order = np.lexsort((kps.xy[:, 0], kps.xy[:, 1], -kps.scores))
        if self.max_keypoints > 0:
            order = order[: self.max_keypoints]
        return kps.subset(order)

    @abstractmethod
    def _detect(self, image: np.ndarray, mask: np.ndarray | None) -> Keypoints:
        """Detect and describe keypoints of a validated (H, W, 3) uint8 image.

        ``mask`` is a validated (H, W) bool array or None; it may be used to restrict detection,
        :meth:`extract` filters by it afterwards in any case.
        """


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 luminance of an (H, W, 3) uint8 RGB image."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def opencv_mask(mask: np.ndarray | None) -> np.ndarray | None:
    """An (H, W) bool mask as the uint8 0/255 mask OpenCV detectors take (None stays None)."""
    return None if mask is None else mask.astype(np.uint8) * 255
