"""The ``gs`` refiner: render-and-compare on the pose with the object's Gaussians fixed.

Only the 6 degrees of freedom move. The pose is ``T = C exp(xi) C^-1 T_init`` where ``C``
translates to the object's centre in the camera of ``T_init``: the twist ``xi = (d * tau,
omega)`` rotates about the object's centre (in camera-aligned axes) and translates by ``tau``
object diameters, so rotation and translation steps have comparable scales for Adam.

The loss (weights in :class:`GSRefinerConfig`) sums

* a silhouette term (squared difference of the rendered alpha and the query mask; opacity
  rendered outside the mask weighs ``silhouette_outside_weight`` of mask left uncovered, since
  an occluder can hide part of the object from the mask but never adds to it; that asymmetry
  also moves a blurred border outwards, a slim object towards the camera, which
  ``silhouette_band_px`` removes at a cost under occlusion),
* a geometric term (chamfer distance of the rendered silhouette edges to the query mask's edges,
  from a distance transform: it pulls from afar where the silhouettes do not overlap),
* a keypoint term, when the initialiser hands over its PnP inliers (``matches``): their robust
  reprojection error, which keeps the rotation where the lighting-invariant correspondences put
  it while the silhouette settles depth and position, and makes the refinement robust to mask
  errors (a learned query mask that bleeds into the background),
* a photometric term invariant to a per-channel gain/bias (``1 - R^2`` of the best affine map
  from render to query inside the mask), so the query's lighting need not match the
  reference's: the silhouette terms carry the pose when appearance differs. ``photometric=
  "relit"`` instead fits a directional relighting through the rendered normals
  (:func:`~pgpose.refiners.losses.relit_photometric_loss`); as a refinement term it did not
  help (default-profile ablation records, refined ADD(S): affine 74.2 %, relit at weight 0.1
  73.3 %, at 0.5 70.0 %, and the normals cost about 1 s more per frame), but as a score after
  the refinement it finds near-symmetric flips (the pose pipeline's ``flip_check``).

It runs coarse to fine (render sizes ``sizes``), stops a stage when the loss has not improved
by ``min_delta`` (relative) for ``patience`` steps, and returns the best pose seen.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import torch

from pgpose.config import cfg_field
from pgpose.errors import ConfigError, PgposeError, ShapeError
from pgpose.geometry import perturb_pose
from pgpose.initializers.base import check_query
from pgpose.refiners.base import RefineResult
from pgpose.refiners.losses import (
    affine_photometric_loss,
    blur,
    edge_distance_map,
    edge_loss,
    outside_weights,
    relit_photometric_loss,
    reprojection_loss,
    silhouette_loss,
)
from pgpose.registry import register
from pgpose.render.fixed import FixedGaussians, fit_longer_side
from pgpose.types import check_pose

#: Photometric models of the ``gs`` refiner (``GSRefinerConfig.photometric``).
PHOTOMETRIC_MODELS = ("relit", "affine")

#: Which of its coarse-to-fine stages :meth:`GSRefiner.refine` runs (its ``part`` argument).
REFINE_PARTS = ("all", "coarse", "fine")


@dataclass
class GSRefinerConfig:
    """Configuration of the ``gs`` refiner."""

    sizes: list[int] = cfg_field([96, 128], "render sizes (longer crop side, px) of the coarse-to-fine stages (at 64 px "
                                            "quick-profile Gaussians render too large and bias the depth)")
    iterations: list[int] = cfg_field([40, 25], "maximum Adam steps per stage")
    again_sizes: list[int] = cfg_field([128], "render sizes of a refinement that starts from a refined pose (the "
                                             "pipeline's mask rounds: only the fine stage)")
    again_iterations: list[int] = cfg_field([20], "maximum Adam steps per stage of such a refinement")
    lr_rotation: float = cfg_field(0.02, "Adam learning rate of the rotation increment (radians)")
    lr_translation: float = cfg_field(0.01, "Adam learning rate of the translation increment (object diameters)")
    silhouette_weight: float = cfg_field(1.0, "weight of the silhouette term")
    silhouette_outside_weight: float = cfg_field(0.25, "weight of rendered opacity outside the query mask relative "
                                                       "to mask left uncovered, in the silhouette term (occluders hide "
                                                       "object, never add it; 1.0: symmetric, 76.7 % refined ADD(S) "
                                                       "on the default-profile ablation records, 0.5: 77.5, 0.25: "
                                                       "80.0, 0.1: 79.2)")
    silhouette_band_px: float = cfg_field(0.0, "rendered opacity within this many pixels outside the query mask weighs "
                                               "1 in the silhouette term, not silhouette_outside_weight: the border stays "
                                               "symmetric, so the fit is not biased towards a nearer object (2: the median "
                                               "ADD-S of correct poses halves on the ablation records, but refined ADD(S) "
                                               "falls 86.7 -> 83.3 %, occluded and eroded masks lose; 0: no band)")
    edge_weight: float = cfg_field(5.0, "weight of the geometric term (edge chamfer, fraction of the crop side)")
    keypoint_weight: float = cfg_field(0.0, "weight of the keypoint term (robust reprojection error of the PnP inliers, "
                                            "fraction of the crop side); 0: matches ignored (20 was neutral on the benchmark)")
    keypoint_delta: float = cfg_field(0.015, "pseudo-Huber scale of the keypoint residuals (fraction of the crop side)")
    max_matches: int = cfg_field(300, "at most this many matches enter the keypoint term (evenly subsampled)")
    photometric: str = cfg_field("affine", "photometric model: 'affine' (per-channel gain and bias) or 'relit' (the "
                                          "render relit by a first-order shading ratio in its normals, per channel, plus a "
                                          "bias; slower and not better as a refinement term, see the module docstring)")
    photometric_weight: float = cfg_field(0.1, "weight of the photometric term")
    photometric_blur: float = cfg_field(1.0, "Gaussian blur (px) of render and query before the photometric term")
    patience: int = cfg_field(8, "stop a stage after this many steps without improvement")
    min_delta: float = cfg_field(1e-3, "relative loss decrease that counts as an improvement")
    min_opacity: float = cfg_field(0.1, "Gaussians with lower opacity are not rendered (0.02 -> 0.1: refined ADD(S) "
                                        "+1.6-1.7 points on three evaluations, the default profile's refinement "
                                        "2.83 -> 2.46 s per frame)")
    colour_pose_grad: bool = cfg_field(True, "the view-dependent colour (SH along each Gaussian's viewing direction) "
                                             "passes its gradient on to the pose; False renders the same image with "
                                             "the pose gradient of the geometry alone and skips the SH backward")
    backend: str = cfg_field("auto", "rasterizer backend")
    posed: bool = cfg_field(True, "on the CPU, render through the posed fast path (object-frame factors precomputed, "
                                  "analytic pose gradient of the projection; same result as the general rasterizer)")
    device: str = cfg_field("cpu", "torch device: cpu or cuda")
    threads: int = cfg_field(1, "torch intra-op CPU threads while refining (tensors are small: 1 avoids contention; 0 keeps)")

    def check(self) -> None:
        """Raise :class:`ConfigError` for inconsistent values."""
        if len(self.sizes) != len(self.iterations) or not self.sizes:
            raise ConfigError(f"refiner 'gs': sizes {self.sizes} and iterations {self.iterations} need the same, non-zero length")
        if len(self.again_sizes) != len(self.again_iterations) or not self.again_sizes:
            raise ConfigError(f"refiner 'gs': again_sizes {self.again_sizes} and again_iterations "
                              f"{self.again_iterations} need the same, non-zero length")
        if not self.silhouette_outside_weight > 0:
            raise ConfigError(f"refiner 'gs': silhouette_outside_weight must be > 0, got {self.silhouette_outside_weight}")
        if self.silhouette_band_px < 0:
            raise ConfigError(f"refiner 'gs': silhouette_band_px must be >= 0, got {self.silhouette_band_px}")
        if self.keypoint_weight < 0:
            raise ConfigError(f"refiner 'gs': keypoint_weight must be >= 0, got {self.keypoint_weight}")
        if self.photometric not in PHOTOMETRIC_MODELS:
            raise ConfigError(f"refiner 'gs': photometric must be one of {', '.join(PHOTOMETRIC_MODELS)}, "
                              f"got {self.photometric!r}")
        if min(self.sizes + self.again_sizes) < 8:
            raise ConfigError(f"refiner 'gs': render sizes must be >= 8 px, got {self.sizes} and {self.again_sizes}")


@register("refiner", "gs", config=GSRefinerConfig)
class GSRefiner:
    """Render-and-compare pose refinement with Adam over a se(3) increment (Gaussians fixed)."""

    name = "gs"

    def __init__(self, cfg: GSRefinerConfig | None = None) -> None:
        self.cfg = cfg or GSRefinerConfig()
        self.cfg.check()
        self._g: FixedGaussians | None = None
        self._center = torch.zeros(3, dtype=torch.float64)
        self._diameter = 1.0

    def attach(self, record: Any) -> None:
        """Keep the record's Gaussians (opaque enough ones), its box centre and diameter."""
        self.attach_gaussians(record.gaussians, float(record.meta.diameter), record.center)

    def attach_gaussians(self, gaussians: Any, diameter: float, center: np.ndarray | None = None) -> None:
        """Use ``gaussians`` (a :class:`GaussianModel`) directly; ``center`` defaults to their mean."""
        self._g = FixedGaussians(gaussians, self.cfg.min_opacity, self.cfg.device, posed=self.cfg.posed)
        c = gaussians.means.detach().double().mean(0).numpy() if center is None else np.asarray(center, np.float64)
        self._center = torch.as_tensor(c, dtype=torch.float64)
        self._diameter = float(diameter)

    def _render(self, T: torch.Tensor, K: torch.Tensor, size: tuple[int, int]) -> dict[str, torch.Tensor]:
        return self._g.render(K, T, size, self.cfg.backend, channels="rgbn" if self.cfg.photometric == "relit" else "rgb",
                              colour_grad=self.cfg.colour_pose_grad)

    def _loss(self, T: torch.Tensor, K: torch.Tensor, size: tuple[int, int], target: torch.Tensor, mask: torch.Tensor,
              dist: torch.Tensor, outside: torch.Tensor, kp: tuple[torch.Tensor, torch.Tensor, torch.Tensor, float] | None = None,
              ) -> tuple[torch.Tensor, dict[str, float]]:
        out = self._render(T.float(), K, size)
        l_sil = silhouette_loss(out["alpha"], mask, outside)
        l_edge = edge_loss(out["alpha"], dist)
        rgb = blur(out["rgb"], self.cfg.photometric_blur)
        if self.cfg.photometric == "relit":
            l_photo = relit_photometric_loss(rgb, target, out["normal"], mask * out["alpha"].detach())
        else:
            l_photo = affine_photometric_loss(rgb, target, mask)
        loss = self.cfg.silhouette_weight * l_sil + self.cfg.edge_weight * l_edge + self.cfg.photometric_weight * l_photo
        terms = {"silhouette": float(l_sil.detach()), "edge": float(l_edge.detach()), "photometric": float(l_photo.detach())}
        if kp is not None:
            l_kp = reprojection_loss(T, kp[0], kp[1], kp[2], kp[3], self.cfg.keypoint_delta)
            loss = loss + self.cfg.keypoint_weight * l_kp
            terms["keypoint"] = float(l_kp.detach())
        return loss, terms

    def _keypoints(self, matches: tuple[np.ndarray, np.ndarray] | None, K: np.ndarray, side: float,
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, float] | None:
        """Float64 tensors ``(K, pts2d, pts3d, side)`` of the keypoint term, or None without matches."""
        if matches is None or self.cfg.keypoint_weight <= 0:
            return None
        p2, p3 = (np.asarray(m, np.float64) for m in matches)
        if p2.ndim != 2 or p2.shape[1] != 2 or p3.shape != (len(p2), 3):
            raise ShapeError(f"refiner 'gs': matches must be ((M, 2), (M, 3)) arrays, got {p2.shape} and {p3.shape}")
        if len(p2) < 4:
            return None
        if len(p2) > self.cfg.max_matches:
            keep = np.linspace(0, len(p2) - 1, self.cfg.max_matches).round().astype(int)
            p2, p3 = p2[keep], p3[keep]
        return torch.from_numpy(K.copy()), torch.from_numpy(p2), torch.from_numpy(p3), float(side)

    def refine(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None, T_init: np.ndarray,
               matches: tuple[np.ndarray, np.ndarray] | None = None, again: bool = False,
               part: str = "all") -> RefineResult:
        """Refine ``T_init`` against a query crop (see :meth:`_refine`; runs with ``cfg.threads``).

        ``again``: ``T_init`` is itself a refined pose (a new mask came after it), so only the
        ``again_sizes`` / ``again_iterations`` stages run.
        ``part``: ``"all"`` stages, only the ``"coarse"`` ones (all but the last; the only one
        where there is one) or only the ``"fine"`` (last) one, so that a caller can rank
        hypotheses after the coarse stages and finish only the winner (with a single stage,
        ``"fine"`` scores ``T_init`` without steps).

        Raises:
            ConfigError: an unknown ``part``.
        """
        if part not in REFINE_PARTS:
            raise ConfigError(f"refiner 'gs': part must be one of {', '.join(REFINE_PARTS)}, got {part!r}")
        before = torch.get_num_threads()
        if self.cfg.threads > 0:
            torch.set_num_threads(self.cfg.threads)
        sizes, iters = (self.cfg.again_sizes, self.cfg.again_iterations) if again else (self.cfg.sizes, self.cfg.iterations)
        if part == "coarse" and len(sizes) > 1:
            sizes, iters = sizes[:-1], iters[:-1]
        elif part == "fine":
            sizes, iters = sizes[-1:], (iters[-1:] if len(sizes) > 1 else [0])
        stages = (list(sizes), list(iters))
        try:
            return self._refine(image, K, mask, T_init, matches, stages)
        finally:
            torch.set_num_threads(before)

    def _refine(self, image: np.ndarray, K: np.ndarray, mask: np.ndarray | None, T_init: np.ndarray,
                matches: tuple[np.ndarray, np.ndarray] | None = None,
                stages: tuple[list[int], list[int]] | None = None) -> RefineResult:
        """Refine ``T_init`` against a query crop.

        Args:
            image: (H, W, 3) uint8 RGB crop.
            K: (3, 3) intrinsics of the crop.
            mask: (H, W) bool object mask of the crop; without one the pose is returned as is.
            T_init: (4, 4) initial object-to-camera pose.
            matches: ``((M, 2) crop pixels, (M, 3) object points)`` of the initialiser's PnP
                inliers (the keypoint term), or None.
            stages: ``(sizes, iterations)`` of the coarse-to-fine stages (default: the config's).

        Returns:
            The best pose found, its loss at the finest stage and the number of steps.
        """
        t0 = time.perf_counter()
        if self._g is None:
            raise PgposeError("refiner 'gs': call attach(record) before refine()")
        image, K, mask = check_query(image, K, mask, "refiner 'gs'")
        T0 = check_pose(T_init, "refiner 'gs': T_init")
        if mask is None or not mask.any():
            return RefineResult(T0.copy(), self.name, status="skipped: no query mask", seconds=time.perf_counter() - t0)
        dev = torch.device(self.cfg.device)
        h, w = image.shape[:2]
        kp = self._keypoints(matches, K, float(max(h, w)))
        c_cam = T0[:3, :3] @ self._center.numpy() + T0[:3, 3]
        C = torch.eye(4, dtype=torch.float64)
        C[:3, 3] = torch.from_numpy(c_cam)
        base = torch.linalg.inv(C) @ torch.from_numpy(T0)  # object pose relative to its centre
        omega = torch.zeros(3, dtype=torch.float64, requires_grad=True)
        tau = torch.zeros(3, dtype=torch.float64, requires_grad=True)

        def pose() -> torch.Tensor:
            xi = torch.cat((tau * self._diameter, omega))
            return C @ perturb_pose(base, xi)

        total_steps = 0
        stage_info = []
        best_xi = (omega.detach().clone(), tau.detach().clone())
        first_loss = last_loss = float("nan")
        terms: dict[str, float] = {}
        sizes, iterations = stages or (self.cfg.sizes, self.cfg.iterations)
        for si, (size, iters) in enumerate(zip(sizes, iterations, strict=True)):
            Ks, (sw, sh) = fit_longer_side(K, h, w, size)
            Kt = torch.as_tensor(Ks, dtype=torch.float32, device=dev)
            tgt = cv2.resize(image, (sw, sh), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
            m = cv2.resize(mask.astype(np.float32), (sw, sh), interpolation=cv2.INTER_AREA)
            tgt_t = blur(torch.from_numpy(tgt).to(dev), self.cfg.photometric_blur)
            m_t = torch.from_numpy(m).to(dev)
            dist_t = torch.from_numpy(edge_distance_map(m)).to(dev)
            out_t = torch.from_numpy(outside_weights(m, self.cfg.silhouette_outside_weight, self.cfg.silhouette_band_px)).to(dev)
            if si == len(sizes) - 1:
                with torch.no_grad():
                    omega.zero_()
                    tau.zero_()
                    first_loss = float(self._loss(pose(), Kt, (sw, sh), tgt_t, m_t, dist_t, out_t, kp)[0])
            with torch.no_grad():
                omega.copy_(best_xi[0])
                tau.copy_(best_xi[1])
            opt = torch.optim.Adam([{"params": [omega], "lr": self.cfg.lr_rotation},
                                    {"params": [tau], "lr": self.cfg.lr_translation}])
            best, since = float("inf"), 0
            steps = 0
            for it in range(iters + 1):
                loss, terms_now = self._loss(pose(), Kt, (sw, sh), tgt_t, m_t, dist_t, out_t, kp)
                val = float(loss.detach())
                if val < best * (1.0 - self.cfg.min_delta):
                    best, since = val, 0
                    best_xi = (omega.detach().clone(), tau.detach().clone())
                    terms = terms_now
                else:
                    since += 1
                if it == iters or since >= self.cfg.patience:
                    break
                opt.zero_grad()
                loss.backward()
                opt.step()
                steps += 1
            total_steps += steps
            last_loss = best
            stage_info.append({"size": size, "steps": steps, "loss": best})
        with torch.no_grad():
            omega.copy_(best_xi[0])
            tau.copy_(best_xi[1])
            T = pose().numpy()
        return RefineResult(T, self.name, loss=last_loss, initial_loss=first_loss, iterations=total_steps,
                            seconds=time.perf_counter() - t0, info={"stages": stage_info, "terms": terms})
