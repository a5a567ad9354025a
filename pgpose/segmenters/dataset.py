"""The ``dataset`` segmenter: object masks stored with the data (``Frame.mask_path``)."""

from __future__ import annotations

import numpy as np

from pgpose.errors import DataError, ShapeError
from pgpose.registry import register
from pgpose.segmenters.base import Segmenter
from pgpose.types import Frame

_HINT = "use a segmenter that needs no stored masks, e.g. --set segmenter=box-grabcut"


@register("segmenter", "dataset")
class DatasetSegmenter(Segmenter):
    """Masks read from the dataset (the frame's ``mask_path``); no computation."""

    name = "dataset"

    def segment(self, frame: Frame, image: np.ndarray | None = None) -> np.ndarray:
        """The stored mask of ``frame`` (see :meth:`Segmenter.segment`).

        Returns:
            (H, W) bool mask.

        Raises:
            DataError: the frame has no mask path or the mask file is missing/unreadable; the
                message names the frame and suggests ``--set segmenter=box-grabcut``.
            ShapeError: ``image`` is given and its size differs from the mask's.
        """
        if frame.mask_path is None:
            raise DataError(
                frame.image_path, f"frame {frame.index} has no object mask in this sequence; {_HINT}"
            )
        try:
            mask = frame.mask()
        except DataError as e:
            raise DataError(e.path, f"{e.problem} (mask of frame {frame.index}); {_HINT}") from None
        if image is not None and np.asarray(image).shape[:2] != mask.shape:
            raise ShapeError(
                f"segmenter 'dataset': frame {frame.index}: mask {frame.mask_path} is {mask.shape}, "
                f"image is {np.asarray(image).shape[:2]}"
            )
        return mask
