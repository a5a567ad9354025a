"""SuperPoint keypoints and descriptors (DeTone et al. 2018) from a local weights file.

The network follows the published architecture: a VGG-style encoder of eight 3x3 convolutions
(``conv1a`` .. ``conv4b`` with 64, 64, 64, 64, 128, 128, 128, 128 channels, ReLU, a 2x2 max-pool
after each of the first three pairs, so features are at 1/8 resolution), a detector head
(``convPa`` 3x3 to 256, ``convPb`` 1x1 to 65 = 8x8 cells + a "no keypoint" dustbin; softmax over
the 65 channels, dustbin dropped, depth-to-space to a full-resolution heatmap) and a descriptor
head (``convDa`` 3x3 to 256, ``convDb`` 1x1 to 256, L2-normalised). Parameter names match the
original release (``conv1a.weight`` ... ``convDb.bias``), so its ``superpoint_v1.pth`` loads as is.

No weights are bundled or downloaded: the user passes a path in the config.

Coordinates: the heatmap pixel ``(i, j)`` gives a keypoint at ``(j + 0.5, i + 0.5)`` (continuous
convention, see :mod:`pgpose.features.base`). Descriptor cell ``(r, c)`` covers pixels
``8r .. 8r+7`` x ``8c .. 8c+7`` and is centred at ``(8c + 4, 8r + 4)``; descriptors are sampled
bilinearly between cell centres (``grid_sample`` with ``align_corners=False`` on the padded
image size realises exactly that mapping) and L2-normalised again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from pgpose.config import cfg_field
from pgpose.errors import ConfigError, DataError
from pgpose.features.base import FeatureExtractor, Keypoints, to_gray
from pgpose.registry import register

#: (name, in_channels, out_channels, kernel) of every convolution, in forward order.
SUPERPOINT_LAYERS: tuple[tuple[str, int, int, int], ...] = (
    ("conv1a", 1, 64, 3),
    ("conv1b", 64, 64, 3),
    ("conv2a", 64, 64, 3),
    ("conv2b", 64, 64, 3),
    ("conv3a", 64, 128, 3),
    ("conv3b", 128, 128, 3),
    ("conv4a", 128, 128, 3),
    ("conv4b", 128, 128, 3),
    ("convPa", 128, 256, 3),
    ("convPb", 256, 65, 1),
    ("convDa", 128, 256, 3),
    ("convDb", 256, 256, 1),
)

#: Downsampling factor of the encoder (three 2x2 max-pools).
CELL = 8

_HOW_TO_PASS = (
    "no SuperPoint weights can be downloaded (pgpose never uses the network); pass a local "
    "state_dict with the original key names (conv1a.weight ... convDb.bias), e.g. "
    "--set initializer.features.weights=/path/superpoint_v1.pth"
)


class SuperPointNet(nn.Module):
    """The SuperPoint network (encoder, detector head, descriptor head).

    Shape:
        - Input: (B, 1, H, W) float32 grey image in [0, 1], H and W multiples of 8.
        - Output: ``(scores, desc)`` with scores (B, 65, H/8, W/8) detector logits and desc
          (B, 256, H/8, W/8) L2-normalised coarse descriptors.
    """

    def __init__(self) -> None:
        super().__init__()
        for name, cin, cout, k in SUPERPOINT_LAYERS:
            setattr(self, name, nn.Conv2d(cin, cout, kernel_size=k, stride=1, padding=k // 2))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Run the network (see the class docstring for shapes)."""
        for i, pair in enumerate(
            (("conv1a", "conv1b"), ("conv2a", "conv2b"), ("conv3a", "conv3b"), ("conv4a", "conv4b"))
        ):
            for name in pair:
                x = F.relu(getattr(self, name)(x))
            if i < 3:
                x = F.max_pool2d(x, kernel_size=2, stride=2)
        logits = self.convPb(F.relu(self.convPa(x)))
        desc = self.convDb(F.relu(self.convDa(x)))
        return logits, F.normalize(desc, p=2, dim=1)


def heatmap_from_logits(logits: torch.Tensor) -> torch.Tensor:
    """Full-resolution keypoint probability from the 65-channel detector logits.

    Shape:
        - logits: (B, 65, Hc, Wc).
        - Output: (B, 1, 8 Hc, 8 Wc), the softmax over 65 with the dustbin dropped, depth-to-space.
    """
    prob = torch.softmax(logits, dim=1)[:, :-1]
    return F.pixel_shuffle(prob, CELL)


def nms_mask(heat: torch.Tensor, radius: int) -> torch.Tensor:
    """Pixels that are the maximum of their ``(2 radius + 1)^2`` neighbourhood.

    Shape:
        - heat: (B, 1, H, W).
        - Output: (B, 1, H, W) bool.
    """
    if radius <= 0:
        return torch.ones_like(heat, dtype=torch.bool)
    pooled = F.max_pool2d(heat, kernel_size=2 * radius + 1, stride=1, padding=radius)
    return heat == pooled


def sample_descriptors(coarse: torch.Tensor, xy: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinearly sample and re-normalise coarse descriptors at keypoints of one image.

    Args:
        coarse: (1, D, Hc, Wc) descriptor map at 1/8 resolution.
        xy: (N, 2) keypoints in continuous pixel coordinates of the (padded) image.
        size: (H, W) = (8 Hc, 8 Wc), the padded image size.

    Returns:
        (N, D) L2-normalised descriptors.
    """
    h, w = size
    grid = torch.stack((xy[:, 0] / w * 2 - 1, xy[:, 1] / h * 2 - 1), dim=-1).view(1, 1, -1, 2)
    desc = F.grid_sample(coarse, grid.to(coarse.dtype), mode="bilinear", align_corners=False)
    return F.normalize(desc[0, :, 0].t(), p=2, dim=1)


def load_superpoint_weights(net: SuperPointNet, path: str | Path) -> None:
    """Load a SuperPoint state_dict (original key naming) into ``net``.

    Accepts a bare state_dict or one wrapped under ``state_dict`` / ``model_state_dict``, with
    or without a ``module.`` prefix (DataParallel checkpoints).

    Raises:
        DataError: the file is missing or unreadable, keys are missing or unexpected, or a
            tensor has the wrong shape; the message lists the offending keys.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(path, f"SuperPoint weights file not found; {_HOW_TO_PASS}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means an unusable file
        raise DataError(
            path, f"cannot read SuperPoint weights ({type(e).__name__}: {e}); {_HOW_TO_PASS}"
        ) from None
    for wrapper in ("state_dict", "model_state_dict"):
        if isinstance(state, dict) and isinstance(state.get(wrapper), dict):
            state = state[wrapper]
    if not isinstance(state, dict):
        raise DataError(path, f"expected a state_dict (mapping of tensors), got {type(state).__name__}")
    state = {k.removeprefix("module."): v for k, v in state.items()}
    expected = net.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise DataError(
            path,
            f"not a SuperPoint v1 state_dict: missing keys {missing or 'none'}; unexpected keys "
            f"{unexpected or 'none'} (expected conv1a.weight ... convDb.bias)",
        )
    bad = [
        f"{k}: {tuple(state[k].shape)} instead of {tuple(v.shape)}"
        for k, v in expected.items()
        if not isinstance(state[k], torch.Tensor) or state[k].shape != v.shape
    ]
    if bad:
        raise DataError(path, "SuperPoint weights have wrong shapes: " + "; ".join(bad))
    net.load_state_dict({k: state[k].float() for k in expected})


@dataclass
class SuperPointConfig:
    """Configuration of the ``superpoint`` feature extractor."""

    weights: str = cfg_field("", "path of a local SuperPoint state_dict (.pth, original key names); required")
    max_keypoints: int = cfg_field(1024, "keep at most this many keypoints, strongest first (0: no limit)")
    detection_threshold: float = cfg_field(0.005, "minimum heatmap probability of a keypoint")
    nms_radius: int = cfg_field(4, "non-maximum suppression radius in pixels")
    remove_borders: int = cfg_field(4, "drop keypoints closer than this many pixels to the image border")
    device: str = cfg_field("cpu", "torch device to run the network on (cpu, cuda)")


@register("feature", "superpoint", config=SuperPointConfig)
class SuperPointExtractor(FeatureExtractor):
    """SuperPoint (DeTone et al. 2018) keypoints with 256-D float32 descriptors, local weights."""

    name = "superpoint"
    binary = False
    descriptor_dim = 256

    def __init__(self, cfg: SuperPointConfig | None = None) -> None:
        """Build the network and load its weights.

        Raises:
            ConfigError: no weights path is configured.
            DataError: the weights file is missing or does not hold SuperPoint weights.
        """
        self.cfg = cfg or SuperPointConfig()
        if not self.cfg.weights:
            raise ConfigError(f"feature 'superpoint': the config field 'weights' is empty; {_HOW_TO_PASS}")
        self.max_keypoints = self.cfg.max_keypoints
        self.device = torch.device(self.cfg.device)
        self.net = SuperPointNet()
        load_superpoint_weights(self.net, self.cfg.weights)
        self.net.eval().to(self.device)

    @torch.no_grad()
    def _detect(self, image: np.ndarray, mask: np.ndarray | None) -> Keypoints:
        h, w = image.shape[:2]
        hp, wp = -(-h // CELL) * CELL, -(-w // CELL) * CELL
        gray = torch.from_numpy(to_gray(image)).to(self.device, torch.float32).div_(255.0)
        x = F.pad(gray[None, None], (0, wp - w, 0, hp - h), mode="replicate")
        logits, coarse = self.net(x)
        heat = heatmap_from_logits(logits)
        valid = torch.zeros((hp, wp), dtype=torch.bool, device=self.device)
        b = self.cfg.remove_borders
        valid[b : max(h - b, b), b : max(w - b, b)] = True
        if mask is not None:
            valid[:h, :w] &= torch.from_numpy(mask).to(self.device)
        heat = torch.where(valid, heat[0, 0], torch.zeros((), device=self.device))[None, None]
        keep = nms_mask(heat, self.cfg.nms_radius) & (heat > self.cfg.detection_threshold)
        rows, cols = torch.nonzero(keep[0, 0], as_tuple=True)
        scores = heat[0, 0, rows, cols]
        xy = torch.stack((cols, rows), dim=-1).to(torch.float32) + 0.5
        if xy.shape[0] == 0:
            return Keypoints.empty(self.descriptor_dim, binary=False)
        desc = sample_descriptors(coarse, xy, (hp, wp))
        return Keypoints(xy.cpu().numpy(), desc.cpu().numpy().astype(np.float32), scores.cpu().numpy())
