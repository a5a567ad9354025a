"""One synthetic frame: the crop, its mask and the full camera frame, composited.

The crop is ray-cast directly at crop resolution through the crop's own intrinsics (no
resampling of the full frame); the full frame is ray-cast separately. Both share the background
photo and the occluder through their pixel maps, so they show the same scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pgpose.data.synth.backgrounds import Background, render_background
from pgpose.data.synth.cameras import Crop, project
from pgpose.data.synth.materials import Lighting
from pgpose.data.synth.occluders import Occluder, render_occluder
from pgpose.data.synth.renderer import RayCaster, RenderResult
from pgpose.types import Camera


@dataclass(frozen=True)
class FrameSpec:
    """Everything random about one frame, drawn before rendering.

    Attributes:
        T_cam_obj: (4, 4) object-to-camera pose.
        crop: the square crop around the projected box.
        background: the photo behind the frame.
        occluder: a partial occluder, or None.
        noise_seed: seed of the sensor noise.
        noise_sigma: standard deviation of the sensor noise (sRGB units in [0, 1]).
    """

    T_cam_obj: np.ndarray
    crop: Crop
    background: Background
    occluder: Occluder | None
    noise_seed: int
    noise_sigma: float


@dataclass
class FrameImages:
    """The rendered images and annotations of one frame.

    Attributes:
        crop: (S, S, 3) uint8 RGB crop.
        mask: (S, S) bool visible-object mask of the crop.
        K_crop: (3, 3) intrinsics of the crop.
        reproj_box: (8, 2) box corners projected into the crop.
        full: (H, W, 3) uint8 RGB full frame, or None.
    """

    crop: np.ndarray
    mask: np.ndarray
    K_crop: np.ndarray
    reproj_box: np.ndarray
    full: np.ndarray | None


def _roi(uv: np.ndarray, margin: int = 2) -> tuple[int, int, int, int]:
    lo = np.floor(uv.min(0)).astype(int) - margin
    hi = np.ceil(uv.max(0)).astype(int) + margin
    return int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])


def _compose(obj: RenderResult, bg: np.ndarray, occ: tuple[np.ndarray, np.ndarray] | None,
             noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Background, object and occluder composited; returns (uint8 image, visible mask)."""
    img = bg.copy()
    win = obj.window
    a = obj.coverage[..., None]
    img[win] = a * obj.color + (1 - a) * img[win]
    visible = obj.full_hit()
    if occ is not None:
        alpha, color = occ
        img = alpha[..., None] * color + (1 - alpha[..., None]) * img
        visible &= alpha < 0.5
    img += noise
    return np.round(np.clip(img, 0, 1) * 255).astype(np.uint8), visible


def render_frame(caster: RayCaster, spec: FrameSpec, full_cam: Camera, lighting: Lighting, box3d: np.ndarray,
                 with_full: bool = True) -> FrameImages:
    """Render one frame.

    Args:
        caster: the object's ray caster.
        spec: the frame's random choices.
        full_cam: the full camera (intrinsics.txt K and frame size).
        lighting: the sequence's lights.
        box3d: (8, 3) box corners in the object frame.
        with_full: also render the full camera frame.

    Returns:
        The frame's images and annotations.
    """
    T, crop = spec.T_cam_obj, spec.crop
    size = crop.size
    K_crop = crop.camera(full_cam).K
    box_crop = project(K_crop, T, box3d)
    rng = np.random.default_rng(spec.noise_seed)
    obj = caster.render(K_crop, T, size, size, lighting, roi=_roi(box_crop))
    bg = render_background(spec.background, size, size, crop)
    occ = render_occluder(spec.occluder, size, size, crop) if spec.occluder is not None else None
    img, mask = _compose(obj, bg, occ, spec.noise_sigma * rng.standard_normal((size, size, 3), dtype=np.float32))
    full = None
    if with_full:
        W, H = full_cam.width, full_cam.height
        obj_f = caster.render(full_cam.K, T, W, H, lighting, roi=_roi(project(full_cam.K, T, box3d)))
        bg_f = render_background(spec.background, W, H)
        occ_f = render_occluder(spec.occluder, W, H) if spec.occluder is not None else None
        full, _ = _compose(obj_f, bg_f, occ_f, spec.noise_sigma * rng.standard_normal((H, W, 3), dtype=np.float32))
    return FrameImages(img, mask, K_crop, box_crop, full)
