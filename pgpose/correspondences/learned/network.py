"""CorrNet: a small fully-convolutional U-Net regressing object coordinates and a mask.

Input: an RGB crop ``(B, 3, H, W)`` in [0, 1] with H and W multiples of 16. Output, at stride
``2`` (``(H/2, W/2)``): a mask logit, 3 normalised object coordinates (the object box spans
[-1, 1]) and a log-scale ``s`` of the coordinate error (a Laplace likelihood's log-scale: low
``s`` = confident). The stem halves the resolution right away, which keeps a 128x128 forward
pass at a few milliseconds on a CPU; coordinates at stride 2 are dense enough for PnP.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from pgpose.errors import ShapeError

#: Input normalisation (images in [0, 1]).
_MEAN, _STD = 0.45, 0.25
#: Total down-sampling factor: input sides must be multiples of it.
DIVISOR = 16
#: Output stride relative to the input.
STRIDE = 2


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
    )


class CorrNet(nn.Module):
    """U-Net with a stride-2 stem, three down/up levels and skip connections.

    Args:
        width: channels at the first level; later levels use 2x, 4x, 6x.

    Shape:
        input (B, 3, H, W) -> dict of ``mask`` (B, H/2, W/2) logits, ``coords`` (B, 3, H/2, W/2),
        ``log_scale`` (B, H/2, W/2).
    """

    def __init__(self, width: int = 24) -> None:
        super().__init__()
        c = [width, 2 * width, 4 * width, 6 * width]
        self.stem = nn.Sequential(nn.Conv2d(3, c[0], 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(c[0]),
                                  nn.ReLU(inplace=True))
        self.enc0 = _block(c[0], c[0])
        self.enc1 = _block(c[0], c[1])
        self.enc2 = _block(c[1], c[2])
        self.enc3 = _block(c[2], c[3])
        self.dec2 = _block(c[3] + c[2], c[2])
        self.dec1 = _block(c[2] + c[1], c[1])
        self.dec0 = _block(c[1] + c[0], c[0])
        self.head = nn.Conv2d(c[0], 5, 1)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        if image.dim() != 4 or image.shape[1] != 3 or image.shape[2] % DIVISOR or image.shape[3] % DIVISOR:
            raise ShapeError(f"CorrNet: expected (B, 3, H, W) with H, W multiples of {DIVISOR}, got {tuple(image.shape)}")
        x = (image - _MEAN) / _STD
        e0 = self.enc0(self.stem(x))
        e1 = self.enc1(F.max_pool2d(e0, 2))
        e2 = self.enc2(F.max_pool2d(e1, 2))
        e3 = self.enc3(F.max_pool2d(e2, 2))
        d2 = self.dec2(torch.cat([F.interpolate(e3, scale_factor=2.0, mode="nearest"), e2], 1))
        d1 = self.dec1(torch.cat([F.interpolate(d2, scale_factor=2.0, mode="nearest"), e1], 1))
        d0 = self.dec0(torch.cat([F.interpolate(d1, scale_factor=2.0, mode="nearest"), e0], 1))
        out = self.head(d0)
        return {"mask": out[:, 0], "coords": out[:, 1:4], "log_scale": out[:, 4]}


def num_parameters(net: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in net.parameters() if p.requires_grad)
