"""Synthetic low-texture objects rendered by ray casting (trimesh + Embree), in the OnePose layout.

The renderer shares no code with pgpose's Gaussian rasterizer, so the data can test it.
"""

from pgpose.data.synth.generate import choose_families, generate
from pgpose.data.synth.shapes import FAMILIES, SynthShape, make_shape

__all__ = ["FAMILIES", "SynthShape", "choose_families", "generate", "make_shape"]
