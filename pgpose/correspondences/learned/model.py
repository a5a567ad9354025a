"""Loading a record's CorrNet and running it on images (shared by the source and the segmenter)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import torch

from pgpose.correspondences.learned.ensemble import ALIGN_STEPS, combine_outputs
from pgpose.correspondences.learned.network import DIVISOR, STRIDE, CorrNet
from pgpose.correspondences.learned.symmetry import axis_rotations
from pgpose.errors import RecordError, ShapeError

#: Record extra holding the weights.
WEIGHTS_FILE = "corrnet.pt"
#: Record extra holding the training statistics.
STATS_FILE = "corrnet.json"


@dataclass
class Prediction:
    """Network output on one image, at the output grid.

    Attributes:
        prob: (h, w) object probability.
        coords: (h, w, 3) object-frame coordinates in metres.
        log_scale: (h, w) predicted log-scale of the coordinate error (lower = more confident).
        uv: (h, w, 2) centres of the output pixels in the *input image's* pixel coordinates
            (continuous convention).
    """

    prob: np.ndarray
    coords: np.ndarray
    log_scale: np.ndarray
    uv: np.ndarray


class CorrNetModel:
    """A trained CorrNet (or an ensemble of them) with its coordinate normalisation.

    Args:
        weights: the content of ``corrnet.pt`` (see :func:`train_corrnet`): ``state_dict``, and
            ``members``, the state dicts of further networks whose predictions are combined with
            it (:mod:`.ensemble`).
    """

    def __init__(self, weights: dict[str, Any]) -> None:
        cfg = weights["config"]
        self.size = int(cfg["size"])
        self.nets = []
        for state in [weights["state_dict"], *weights.get("members", [])]:
            net = CorrNet(int(cfg["width"]))
            net.load_state_dict(state)
            self.nets.append(net.eval())
        self.centre = np.asarray(weights["centre"], np.float64)
        self.half = np.asarray(weights["half_extent"], np.float64)
        self.symmetric = bool(weights["symmetric"])
        axis = int(weights.get("axis", 2))
        self._rotations = axis_rotations(axis, ALIGN_STEPS) if self.symmetric and len(self.nets) > 1 else None
        self._scale = torch.tensor(self.half, dtype=torch.float32)

    @property
    def net(self) -> CorrNet:
        """The first (or only) network."""
        return self.nets[0]

    @classmethod
    def from_record(cls, record: Any) -> CorrNetModel:
        """The network stored in an object record.

        Raises:
            RecordError: the record has no ``corrnet.pt``.
        """
        if WEIGHTS_FILE not in record.extra_names():
            raise RecordError(record.path, "record built without the correspondence network; rebuild with "
                              "`pgpose build` (the build stage 'corrnet' trains it) or pick another "
                              "correspondence source, e.g. --set initializer.features=sift")
        return cls(record.extra(WEIGHTS_FILE))

    def predict(self, image: np.ndarray, size: tuple[int, int] | None = None) -> Prediction:
        """Run the network on an image resized to ``size`` (default: the training square).

        Args:
            image: (H, W, 3) uint8 RGB.
            size: (width, height) network input, multiples of 16.

        Returns:
            The :class:`Prediction` on the output grid (``size / 2``).
        """
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ShapeError(f"CorrNet: expected an (H, W, 3) uint8 RGB image, got {image.shape} {image.dtype}")
        H, W = image.shape[:2]
        w, h = size or (self.size, self.size)
        if w % DIVISOR or h % DIVISOR:
            raise ShapeError(f"CorrNet: network input size must be a multiple of {DIVISOR}, got {w}x{h}")
        interp = cv2.INTER_AREA if w < W else cv2.INTER_LINEAR
        x = cv2.resize(image, (w, h), interpolation=interp)
        x = torch.from_numpy(x).permute(2, 0, 1)[None].float() / 255.0
        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # one small image: a single thread is fastest, and robust on a busy machine
        try:
            with torch.no_grad():
                p, coords, ls = combine_outputs([net(x) for net in self.nets], 0, self._rotations, self._scale)
        finally:
            torch.set_num_threads(threads)
        prob = p.numpy()
        c = coords.permute(1, 2, 0).double().numpy() * self.half + self.centre
        ls = ls.numpy()
        gh, gw = prob.shape
        jj, ii = np.meshgrid(np.arange(gw), np.arange(gh))
        # output pixel (i, j) covers network pixels [STRIDE j, STRIDE (j+1)); network u = image u * w / W
        uv = np.stack([(jj + 0.5) * STRIDE * W / w, (ii + 0.5) * STRIDE * H / h], -1)
        return Prediction(prob, c, ls, uv)
