"""Training views: reference frames resized to the training resolution, as tensors."""

from __future__ import annotations

from collections.abc import Sequence as Seq
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from pgpose.types import Camera, Frame


@dataclass
class TrainView:
    """One reference view at training resolution.

    Attributes:
        image: (H, W, 3) float32 RGB in [0, 1].
        mask: (H, W) float32 object mask in {0, 1}.
        K: (3, 3) float32 intrinsics at this resolution.
        T_cam_obj: (4, 4) float32 object-to-camera pose.
        index: frame index in its sequence.
    """

    image: torch.Tensor
    mask: torch.Tensor
    K: torch.Tensor
    T_cam_obj: torch.Tensor
    index: int

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        return int(self.image.shape[0])


def _resized(image: np.ndarray, mask: np.ndarray, K: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area-resize ``image`` and ``mask`` to ``size`` px on the longer side.

    Returns:
        The resized image (same dtype), the mask re-binarised at 0.5 and the scaled K.
    """
    h, w = image.shape[:2]
    cam = Camera(np.asarray(K, np.float64), w, h).scaled(size / max(h, w))
    img = cv2.resize(image, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
    m = cv2.resize(mask.astype(np.float32), (cam.width, cam.height), interpolation=cv2.INTER_AREA) > 0.5
    return img, m, cam.K


def _to_view(image: np.ndarray, mask: np.ndarray, K: np.ndarray, T_cam_obj, index: int) -> TrainView:
    return TrainView(
        image=torch.from_numpy(np.ascontiguousarray(image, dtype=np.float32)),
        mask=torch.from_numpy(mask.astype(np.float32)),
        K=torch.from_numpy(K.astype(np.float32)),
        T_cam_obj=torch.as_tensor(np.asarray(T_cam_obj, dtype=np.float32)),
        index=index,
    )


def make_view(image: np.ndarray, mask: np.ndarray, K: np.ndarray, T_cam_obj: np.ndarray, size: int, index: int = 0) -> TrainView:
    """Resize one frame to ``size`` pixels on its longer side and convert it to a :class:`TrainView`.

    Args:
        image: (H, W, 3) uint8 RGB.
        mask: (H, W) bool object mask.
        K: (3, 3) intrinsics of ``image``.
        T_cam_obj: (4, 4) pose.
        size: target size of the longer side in pixels.
        index: frame index kept for reference.
    """
    img, m, Ks = _resized(image, mask, K, size)
    return _to_view(img.astype(np.float32) / 255.0, m, Ks, T_cam_obj, index)


def resize_view(view: TrainView, size: int) -> TrainView:
    """``view`` with its longer side resized to ``size`` pixels (itself when it already is).

    Resized as :func:`make_view` resizes a frame, so down-sizing a view gives the same result as
    making it at ``size`` from the frame (up to the rounding of already-resized pixels).
    """
    if max(view.height, view.width) == size:
        return view
    img, m, Ks = _resized(view.image.numpy(), view.mask.numpy(), view.K.numpy(), size)
    return _to_view(img, m, Ks, view.T_cam_obj.numpy(), view.index)


def resize_views(views: Seq[TrainView], size: int) -> list[TrainView]:
    """:func:`resize_view` for every view."""
    return [resize_view(v, size) for v in views]


def make_views(frames: Seq[Frame], masks: Seq[np.ndarray], size: int) -> list[TrainView]:
    """:func:`make_view` for every frame (images are read here)."""
    return [make_view(f.image(), m, f.K, f.T_cam_obj, size, f.index) for f, m in zip(frames, masks)]
