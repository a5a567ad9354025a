"""The common interface of segmenters (kind ``segmenter``): an object mask per frame."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from pgpose.errors import ShapeError
from pgpose.types import Frame


def frame_image(frame: Frame, image: np.ndarray | None, where: str) -> np.ndarray:
    """The (H, W, 3) uint8 RGB image of ``frame``: ``image`` when given, else read from disk.

    Raises:
        ShapeError: a given ``image`` is not (H, W, 3) uint8.
        DataError: the frame's image file is missing or unreadable.
    """
    if image is None:
        return frame.image()
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ShapeError(
            f"{where}: frame {frame.index}: expected an (H, W, 3) uint8 image, got {image.shape} {image.dtype}"
        )
    return image


class Segmenter(ABC):
    """Base class of segmenters.

    Attributes:
        name: the registry name.
    """

    name: str = ""

    @abstractmethod
    def segment(self, frame: Frame, image: np.ndarray | None = None) -> np.ndarray:
        """The object mask of one frame.

        Args:
            frame: the frame (intrinsics, pose and file paths).
            image: its (H, W, 3) uint8 RGB image, or None to read ``frame.image_path``.

        Returns:
            (H, W) bool mask, True on the object.
        """

    def segment_sequence(
        self, frames: list[Frame], box3d: np.ndarray, images: list[np.ndarray] | None = None
    ) -> list[np.ndarray]:
        """Object masks of all frames of a sequence.

        The base implementation segments each frame on its own; sequence-aware segmenters
        override it to make the masks consistent across views.

        Args:
            frames: F frames.
            box3d: (8, 3) corners of the object's 3D box in the object frame (metres).
            images: optional F (H, W, 3) uint8 RGB images of the frames (read from disk if None).

        Returns:
            F (H, W) bool masks.
        """
        images = images if images is not None else [None] * len(frames)
        if len(images) != len(frames):
            raise ShapeError(f"{self.name}: got {len(images)} images for {len(frames)} frames")
        return [self.segment(f, im) for f, im in zip(frames, images, strict=True)]
