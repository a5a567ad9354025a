"""The ``box-grabcut`` segmenter: GrabCut seeded by the projected 3D box, carved across views.

Per view, the object's 3D box is projected with the frame's ``K`` and ``T_cam_obj``; its convex
hull ``P`` seeds GrabCut (``cv2.grabCut`` with a label mask):

* outside ``P`` dilated by ``margin_px``: background (fixed);
* inside that, outside the core: probable background;
* the core, ``P`` scaled by ``core_scale`` about its centroid: probable foreground.

GrabCut runs on a crop around the hull (``context`` times its size on each side) so the colour
models describe the local background. Optionally only the largest connected component is kept.

Across views (:meth:`BoxGrabCutSegmenter.segment_sequence`) the masks are made consistent by
*carving*: voxels of the box are kept when they fall inside the GrabCut masks of at least
``vote_fraction`` of the views that see them (:mod:`pgpose.segmenters.carving`). The carved hull
is re-projected into each view as a silhouette ``H`` (voxel splats of radius ``r``) with interior
``C = erode(H, r)``, and the final mask is

    ``final = (G and H) or (holes(G) and C)``

where ``G`` is the view's GrabCut mask and ``holes(G)`` the background regions it encloses:
GrabCut pixels the other views do not support are dropped (background leaking into the box), and
holes of ``G`` that the consensus hull covers are filled (object parts GrabCut lost in this view,
e.g. under a highlight). Only enclosed holes are filled, so the vote tolerance cannot grow a
view's mask past its own outline.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from pgpose.config import cfg_field
from pgpose.errors import DataError, ShapeError
from pgpose.registry import register
from pgpose.segmenters.base import Segmenter, frame_image
from pgpose.segmenters.carving import carve_visual_hull, hull_silhouette
from pgpose.segmenters.grabcut import largest_component
from pgpose.segmenters.projection import convex_mask, project_points, scaled_about_centroid
from pgpose.types import Frame, check_K, check_pose


@dataclass
class BoxGrabCutConfig:
    """Configuration of the ``box-grabcut`` segmenter."""

    iterations: int = cfg_field(5, "GrabCut iterations per view")
    core_scale: float = cfg_field(
        0.5, "scale (about the centroid) of the projected box hull seeded as probable foreground"
    )
    margin_px: int = cfg_field(
        3, "pixels around the projected box still labelled probable background (box/pose error)"
    )
    context: float = cfg_field(
        0.5, "GrabCut crop: hull bounding box grown by this fraction of its size on each side"
    )
    keep_largest: bool = cfg_field(True, "keep only the largest connected component of each GrabCut mask")
    carve: bool = cfg_field(True, "make sequence masks consistent by voxel carving (segment_sequence)")
    voxel_resolution: int = cfg_field(48, "carving voxels along the longest side of the 3D box")
    vote_fraction: float = cfg_field(
        0.9, "fraction of the views seeing a voxel whose GrabCut mask must contain it"
    )
    seed: int = cfg_field(0, "seed of OpenCV's RNG for GrabCut's colour-model initialisation")


@register("segmenter", "box-grabcut", config=BoxGrabCutConfig)
class BoxGrabCutSegmenter(Segmenter):
    """GrabCut seeded by the projected 3D box, made multi-view consistent by voxel carving."""

    name = "box-grabcut"

    def __init__(self, cfg: BoxGrabCutConfig | None = None) -> None:
        self.cfg = cfg or BoxGrabCutConfig()
        if self.cfg.iterations < 1:
            raise ShapeError(f"segmenter 'box-grabcut': iterations must be >= 1, got {self.cfg.iterations}")
        if not 0.0 < self.cfg.core_scale < 1.0:
            raise ShapeError(
                f"segmenter 'box-grabcut': core_scale must be in (0, 1), got {self.cfg.core_scale}"
            )

    # -- one view ---------------------------------------------------------------------------
    def grabcut(self, image: np.ndarray, hull_uv: np.ndarray) -> np.ndarray:
        """GrabCut of one image seeded by a projected box.

        Args:
            image: (H, W, 3) uint8 RGB image.
            hull_uv: (N, 2) projected box corners, continuous pixel coordinates.

        Returns:
            (H, W) bool foreground mask (all False when the box misses the image).
        """
        h, w = image.shape[:2]
        hull = convex_mask(hull_uv, (h, w))
        if not hull.any():
            return hull
        m = self.cfg.margin_px
        near = (
            cv2.dilate(hull.astype(np.uint8), np.ones((2 * m + 1, 2 * m + 1), np.uint8)).astype(bool)
            if m > 0
            else hull
        )
        core = convex_mask(scaled_about_centroid(hull_uv, self.cfg.core_scale), (h, w))
        labels = np.full((h, w), cv2.GC_BGD, dtype=np.uint8)
        labels[near] = cv2.GC_PR_BGD
        labels[core] = cv2.GC_PR_FGD
        rows, cols = np.nonzero(near)
        y0, y1, x0, x1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        gy, gx = int(self.cfg.context * (y1 - y0)), int(self.cfg.context * (x1 - x0))
        y0, y1, x0, x1 = max(0, y0 - gy), min(h, y1 + gy), max(0, x0 - gx), min(w, x1 + gx)
        crop = np.ascontiguousarray(labels[y0:y1, x0:x1])
        is_fg = crop == cv2.GC_PR_FGD
        if not is_fg.any() or is_fg.all():
            # GrabCut needs samples of both colour models; fall back to the seed itself.
            return core if core.any() else hull
        cv2.setRNGSeed(self.cfg.seed)
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        cv2.grabCut(
            np.ascontiguousarray(image[y0:y1, x0:x1]),
            crop,
            None,
            bgd,
            fgd,
            self.cfg.iterations,
            cv2.GC_INIT_WITH_MASK,
        )
        out = np.zeros((h, w), dtype=bool)
        out[y0:y1, x0:x1] = (crop == cv2.GC_FGD) | (crop == cv2.GC_PR_FGD)
        return largest_component(out) if self.cfg.keep_largest else out

    def segment(
        self, frame: Frame, image: np.ndarray | None = None, *, box3d: np.ndarray | None = None
    ) -> np.ndarray:
        """GrabCut mask of one frame (no carving).

        Args:
            frame: the frame; with ``box3d`` its ``K`` and ``T_cam_obj`` project the box,
                otherwise its ``reproj_box`` (8, 2) (continuous pixel coordinates) is used.
            image: (H, W, 3) uint8 RGB image, or None to read it from disk.
            box3d: optional (8, 3) box corners in the object frame.

        Returns:
            (H, W) bool mask.

        Raises:
            DataError: neither ``box3d`` with a frame pose nor ``frame.reproj_box`` is
                available, or the box is behind the camera.
        """
        image = frame_image(frame, image, "segmenter 'box-grabcut'")
        if box3d is not None:
            uv = self._project_box(frame, box3d)
        elif frame.reproj_box is not None:
            uv = np.asarray(frame.reproj_box, dtype=np.float64).reshape(-1, 2)
        else:
            raise DataError(
                frame.image_path,
                f"frame {frame.index}: box-grabcut needs the object's 3D box (segment_sequence / box3d=) "
                "or the frame's projected box (reproj_box)",
            )
        return self.grabcut(image, uv)

    # -- a sequence ---------------------------------------------------------------------------
    def segment_sequence(
        self, frames: list[Frame], box3d: np.ndarray, images: list[np.ndarray] | None = None
    ) -> list[np.ndarray]:
        """Masks of all frames, GrabCut per view then carved for consistency (module docstring).

        Args:
            frames: F frames with ``K`` and ``T_cam_obj``.
            box3d: (8, 3) box corners in the object frame, metres.
            images: optional F (H, W, 3) uint8 RGB images (read from disk if None).

        Returns:
            F (H, W) bool masks.

        Raises:
            DataError: a frame has no pose or the box is behind its camera.
            ShapeError: ``box3d`` is not (8, 3) or ``images`` does not match ``frames``.
        """
        box3d = self._check_box(box3d)
        images = images if images is not None else [None] * len(frames)
        if len(images) != len(frames):
            raise ShapeError(f"segmenter 'box-grabcut': got {len(images)} images for {len(frames)} frames")
        imgs = [frame_image(f, im, "segmenter 'box-grabcut'") for f, im in zip(frames, images, strict=True)]
        masks = [self.grabcut(im, self._project_box(f, box3d)) for f, im in zip(frames, imgs, strict=True)]
        if not self.cfg.carve or not frames:
            return masks
        Ks = [check_K(f.K, f"frame {f.index} K") for f in frames]
        poses = [np.asarray(f.T_cam_obj, dtype=np.float64) for f in frames]
        hull = carve_visual_hull(
            masks,
            Ks,
            poses,
            box3d,
            resolution=self.cfg.voxel_resolution,
            vote_fraction=self.cfg.vote_fraction,
        )
        out = []
        for g, K, T in zip(masks, Ks, poses, strict=True):
            sil, r = hull_silhouette(hull, K, T, g.shape)
            interior = cv2.erode(
                sil.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            )
            holes = ndimage.binary_fill_holes(g) & ~g
            out.append((g & sil) | (holes & interior.astype(bool)))
        return out

    # -- helpers --------------------------------------------------------------------------------
    @staticmethod
    def _check_box(box3d: np.ndarray) -> np.ndarray:
        box3d = np.asarray(box3d, dtype=np.float64)
        if box3d.shape != (8, 3):
            raise ShapeError(
                f"segmenter 'box-grabcut': box3d must be (8, 3) corners, got shape {box3d.shape}"
            )
        return box3d

    def _project_box(self, frame: Frame, box3d: np.ndarray) -> np.ndarray:
        box3d = self._check_box(box3d)
        if frame.T_cam_obj is None:
            raise DataError(
                frame.image_path, f"frame {frame.index} has no pose T_cam_obj; box-grabcut needs posed frames"
            )
        T = check_pose(frame.T_cam_obj, f"frame {frame.index} T_cam_obj")
        uv, z = project_points(box3d, check_K(frame.K, f"frame {frame.index} K"), T)
        if np.any(z <= 0):
            raise DataError(
                frame.image_path, f"frame {frame.index}: the 3D box is (partly) behind the camera"
            )
        return uv
