"""Scoring pose hypotheses by rendering the object's Gaussians at them.

Two initialisers can disagree (PnP on learned correspondences, template retrieval); the pose
whose rendered silhouette overlaps the query's mask best is the likelier one
(:meth:`SilhouetteScorer.iou`). Hypotheses that differ by a near-symmetry of the shape have the
same silhouette; the edges *inside* it (between faces, around a cap) still differ, and their
orientations do not depend on the lighting: :meth:`SilhouetteScorer.orientation` measures how
well the rendered image's gradient orientations agree with the query's. Rendering at a small
size costs a few milliseconds per hypothesis.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import torch

from pgpose.errors import PgposeError
from pgpose.refiners.losses import relit_photometric_loss
from pgpose.render.fixed import FixedGaussians, fit_longer_side
from pgpose.segmenters.grabcut import mask_iou


class SilhouetteScorer:
    """Silhouette IoU of the object's Gaussians rendered at a pose against a query mask.

    Args:
        size: longer side (px) the crop is scored at.
        min_opacity: Gaussians with lower opacity are not rendered.
        backend: rasterizer backend.
    """

    def __init__(self, size: int = 64, min_opacity: float = 0.02, backend: str = "auto") -> None:
        self.size = int(size)
        self.min_opacity = float(min_opacity)
        self.backend = backend
        self._g: FixedGaussians | None = None

    def attach(self, gaussians: Any) -> None:
        """Keep the (opaque enough) Gaussians of a :class:`GaussianModel`."""
        self._g = FixedGaussians(gaussians, self.min_opacity)

    def _render_at(self, T_cam_obj: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                   channels: str = "rgb") -> dict | None:
        """The render of a crop of ``shape`` (H, W) at the scoring size (None behind the camera)."""
        if self._g is None:
            raise PgposeError("SilhouetteScorer: call attach(gaussians) first")
        T = np.asarray(T_cam_obj, np.float64)
        Ks, (sw, sh) = fit_longer_side(K, *shape, self.size)
        if T[2, 3] <= 0:
            return None
        with torch.no_grad():
            return self._g.render(torch.as_tensor(Ks, dtype=torch.float32), torch.as_tensor(T, dtype=torch.float32),
                                  (sw, sh), self.backend, channels=channels)

    def _render(self, T_cam_obj: np.ndarray, K: np.ndarray, mask: np.ndarray,
                channels: str = "rgb") -> tuple[dict | None, np.ndarray]:
        """The render at the scoring size (None behind the camera) and the query mask resized to it."""
        _, (sw, sh) = fit_longer_side(K, *mask.shape, self.size)
        small = cv2.resize(mask.astype(np.float32), (sw, sh), interpolation=cv2.INTER_AREA) > 0.5
        return self._render_at(T_cam_obj, K, mask.shape, channels), small

    def render_all(self, T_cam_obj: np.ndarray, K: np.ndarray, shape: tuple[int, int]) -> dict | None:
        """Every output of the render (``alpha``, ``depth``, ...) of a crop of ``shape`` (H, W) at
        the scoring size; None when the object is behind the camera."""
        return self._render_at(T_cam_obj, K, shape, channels="all")

    def silhouette(self, T_cam_obj: np.ndarray, K: np.ndarray, shape: tuple[int, int]) -> np.ndarray | None:
        """The rendered silhouette (alpha > 0.5), rendered at the scoring size and resized to ``shape``.

        Args:
            T_cam_obj: (4, 4) pose.
            K: (3, 3) intrinsics of the crop.
            shape: ``(H, W)`` of the crop.

        Returns:
            (H, W) bool silhouette, or None when the object is behind the camera.
        """
        out = self._render_at(T_cam_obj, K, shape)
        if out is None:
            return None
        sil = (out["alpha"].numpy() > 0.5).astype(np.uint8)
        return cv2.resize(sil, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST).astype(bool)

    def iou(self, T_cam_obj: np.ndarray, K: np.ndarray, mask: np.ndarray) -> float:
        """IoU of the rendered silhouette (alpha > 0.5) and ``mask``.

        Args:
            T_cam_obj: (4, 4) pose hypothesis.
            K: (3, 3) intrinsics of the crop.
            mask: (H, W) bool query mask.

        Returns:
            IoU in [0, 1] (0 when both are empty or the object is behind the camera).
        """
        out, small = self._render(T_cam_obj, K, mask)
        return 0.0 if out is None else mask_iou(out["alpha"].numpy() > 0.5, small)

    def fit_translation(self, T_cam_obj: np.ndarray, K: np.ndarray, mask: np.ndarray, center: np.ndarray,
                        iterations: int = 3, depth_range: float = 0.0, depth_steps: int = 0,
                        ) -> tuple[np.ndarray, float, float]:
        """Move a pose's translation so its silhouette's centroid and area match the mask's.

        The rotation is kept. Each iteration renders the silhouette, shifts the object's centre
        in the image by the centroid difference and scales its distance by
        ``sqrt(rendered area / mask area)``. PnP on regressed coordinates places the object
        too close (predictions shrink towards the object's centre where they are unsure), while
        its rotation is usually better than its depth; the silhouette pins the depth. Matching
        the area is biased where the rotation is a few degrees off (an elongated object's
        projected area changes with it), so the distance may then be searched: ``depth_steps``
        scales of it evenly over ``1 +- depth_range`` along the ray through the centre, keeping
        the best silhouette IoU.

        Args:
            T_cam_obj: (4, 4) pose hypothesis.
            K: (3, 3) intrinsics of the crop.
            mask: (H, W) bool query mask.
            center: (3,) object-frame point about which the pose moves (the box centre).
            iterations: render-and-move steps.
            depth_range: half-width of the distance search, as a fraction of the distance.
            depth_steps: number of distances searched (0 or 1: no search).

        Returns:
            ``(T, iou_before, iou_after)``: the pose with the best silhouette IoU seen (the
            input pose when no step improves it) and the IoUs before and after.
        """
        T = np.array(T_cam_obj, np.float64)
        center = np.asarray(center, np.float64)
        best_T, best_iou, first = T.copy(), -1.0, 0.0
        Ks, _ = fit_longer_side(K, *mask.shape, self.size)
        for it in range(iterations + 1):
            out, small = self._render(T, K, mask)
            if out is None:
                break
            alpha = out["alpha"].numpy() > 0.5
            iou = mask_iou(alpha, small)
            if it == 0:
                first = iou
            if iou > best_iou:
                best_T, best_iou = T.copy(), iou
            if it == iterations or alpha.sum() < 4 or small.sum() < 4:
                break
            ys, xs = np.nonzero(alpha)
            ym, xm = np.nonzero(small)
            c = T[:3, :3] @ center + T[:3, 3]
            p = Ks @ c
            uv = p[:2] / p[2] + np.array([xm.mean() - xs.mean(), ym.mean() - ys.mean()])
            ray = np.linalg.solve(Ks, np.array([uv[0], uv[1], 1.0]))
            c_new = ray / ray[2] * (c[2] * np.sqrt(alpha.sum() / small.sum()))
            T[:3, 3] = c_new - T[:3, :3] @ center
        if depth_steps > 1 and depth_range > 0 and best_iou > 0:
            c = best_T[:3, :3] @ center + best_T[:3, 3]
            T0 = best_T.copy()
            for s in np.linspace(1.0 - depth_range, 1.0 + depth_range, int(depth_steps)):
                T = T0.copy()
                T[:3, 3] = c * s - T0[:3, :3] @ center
                iou = self.iou(T, K, mask)
                if iou > best_iou:
                    best_T, best_iou = T, iou
        return best_T, float(first), float(max(best_iou, 0.0))

    def orientation(self, T_cam_obj: np.ndarray, K: np.ndarray, image: np.ndarray, mask: np.ndarray,
                    blur: float = 1.0) -> float:
        """Gradient-orientation agreement of the render at a pose and the query crop.

        ``sum (g_r . g_q)^2 / sqrt(sum |g_r|^4 sum |g_q|^4)`` over the pixels inside both the
        rendered and the query silhouette (eroded by one pixel), with ``g`` the Sobel gradients
        of the blurred grey images: 1 when every gradient is parallel (of either sign, so a
        change of shading polarity does not matter), 0 when perpendicular.

        Args:
            T_cam_obj: (4, 4) pose hypothesis.
            K: (3, 3) intrinsics of the crop.
            image: (H, W, 3) uint8 RGB crop.
            mask: (H, W) bool query mask.
            blur: Gaussian blur (px, at the scoring size) before the gradients.

        Returns:
            The agreement in [0, 1] (0 without overlap).
        """
        out, small = self._render(T_cam_obj, K, mask)
        if out is None:
            return 0.0
        rendered = out["rgb"].numpy().astype(np.float32)
        query = cv2.resize(image, small.shape[::-1], interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
        inside = cv2.erode((small & (out["alpha"].numpy() > 0.5)).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        if not inside.any():
            return 0.0
        grads = []
        for img in (rendered, query):
            grey = cv2.GaussianBlur(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), (0, 0), blur)
            grads.append((cv2.Sobel(grey, cv2.CV_32F, 1, 0)[inside], cv2.Sobel(grey, cv2.CV_32F, 0, 1)[inside]))
        (rx, ry), (qx, qy) = grads
        dot = (rx * qx + ry * qy).astype(np.float64)
        nr, nq = (rx * rx + ry * ry).astype(np.float64), (qx * qx + qy * qy).astype(np.float64)
        den = np.sqrt((nr * nr).sum() * (nq * nq).sum())
        return float((dot * dot).sum() / den) if den > 0 else 0.0

    def relit(self, T_cam_obj: np.ndarray, K: np.ndarray, image: np.ndarray, mask: np.ndarray,
              min_pixels: int = 20) -> float:
        """How much of the query's appearance the render at a pose cannot explain under any light.

        Per channel, the query is fitted as the render relit by a first-order shading ratio in
        the rendered normals plus a bias (:func:`~pgpose.refiners.losses.relit_photometric_loss`)
        over the pixels inside both the query mask and the rendered silhouette; the score is the
        unexplained fraction of the query's variance.
        At the right pose a new light costs nothing; a near-symmetric flip with the same
        silhouette puts the faces, hence the shading changes, elsewhere. Measured on the
        default-profile ablation records with the true masks at the scoring size 64: median
        0.12 at the true poses, 0.14 at correct estimates, 0.72 at wrong ones.

        Args:
            T_cam_obj: (4, 4) pose hypothesis.
            K: (3, 3) intrinsics of the crop.
            image: (H, W, 3) uint8 RGB crop.
            mask: (H, W) bool query mask.
            min_pixels: fewer overlapping pixels than this score 1.

        Returns:
            The unexplained fraction in [0, 1] (1: no overlap, or behind the camera).
        """
        out, small = self._render(T_cam_obj, K, mask, channels="rgbn")
        if out is None:
            return 1.0
        inside = small & (out["alpha"].numpy() > 0.5)
        if inside.sum() < min_pixels:
            return 1.0
        query = cv2.resize(image, small.shape[::-1], interpolation=cv2.INTER_AREA)[inside] / 255.0
        pix = [torch.from_numpy(np.asarray(a, np.float64)) for a in (out["rgb"].numpy()[inside], query,
                                                                       out["normal"].numpy()[inside])]
        # ridge ~0: the plain least-squares fit (a one-face view is rank-deficient, hence not exactly 0)
        return float(relit_photometric_loss(*pix, torch.ones(len(query), dtype=torch.float64), ridge=1e-9))
