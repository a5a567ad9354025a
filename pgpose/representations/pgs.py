"""Planar Gaussian splatting (PGS), the paper's object representation.

Following the paper (and PGSR where the paper is terse):

1. train vanilla 3DGS ``G(0)``;
2. render planar depth from the reference views, back-project and fuse into one cloud;
3. detect planes by RANSAC on local neighbourhoods (normal: smallest-eigenvalue eigenvector
   of the inliers' covariance), see :mod:`pgpose.representations.planes`;
4. flatten every Gaussian (its shortest scale to ~0) and rotate those near a plane so their
   shortest axis follows that plane's normal;
5. optimise ``lambda_photo L_photo + lambda_norm L_norm + lambda_plane L_plane`` (plus a small
   PGSR-style flatness term keeping the shortest scale small), the plane term reaching the
   rotations through each Gaussian's normal; ``L_photo`` and the silhouette term leave out a
   band of ``planar_boundary_band`` pixels along the mask boundaries;
6. repeat 2-5 until the planes stop changing (or ``rounds`` is reached).

The ``no-coplanarity`` ablation is this component with ``coplanarity_weight=0``: Gaussians are
still flattened and normal-consistent, but not pulled onto the detected planes.

The plane settings (:data:`FACE_PLANE_DETECTION`, ``assign_distance``, ``coplanarity_weight``)
are looser than the paper's local ones: detection loose enough that a face the silhouettes leave
bulging (on the visual hull, e.g. a slope seen only from above) is one plane, each plane laid at
a low quantile of its points along its normal, through the face's carved edges, instead of
through their centroid (``planes.offset_quantile``), and a coplanarity weight strong enough to
move the Gaussians there. The paper's tight local thresholds are the ``local-planes`` variant
(:data:`pgpose.variants.LOCAL_PLANES`); see the README for the measurements behind the choice.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from pgpose.config import cfg_field
from pgpose.registry import register
from pgpose.representations.base import Checkpointer, FitResult, NoCheckpoints, Progress
from pgpose.representations.gaussians import GaussianModel
from pgpose.representations.keyframes import fps_views
from pgpose.representations.losses import coplanarity_loss, normal_consistency_loss
from pgpose.representations.planes import PlaneDetectionConfig, PlaneSet, detect_planes, plane_change
from pgpose.representations.render_cloud import render_cloud
from pgpose.representations.vanilla import VanillaConfig, init_gaussians, train_stage
from pgpose.representations.views import TrainView, resize_views

#: Plane detection of planar GS: loose thresholds and each plane through its faces' carved edges
#: (the 5 % quantile of its points along the outward normal; a hull bulges outwards from a face,
#: never inwards). Wedge median depth error against the paper's local thresholds 1.76 -> 1.20 %
#: of the diameter in one run of benchmarks/recon.py, 1.84 -> 1.56 % in another (README, Reconstruction).
FACE_PLANE_DETECTION = PlaneDetectionConfig(distance_threshold=0.05, normal_threshold_deg=25.0, merge_angle_deg=15.0,
                                            offset_quantile=0.05)


@dataclass
class PGSConfig(VanillaConfig):
    """Planar GS: vanilla fields train G(0); the fields below drive the planar rounds."""

    planar_iterations: int = cfg_field(500, "optimisation steps per planar round")
    planar_train_size: int = cfg_field(
        0, "training resolution of plane detection and the planar rounds, longer side in pixels (0: train_size); "
        "256 lowers the depth error (flattened Gaussians on texture-free faces are placed only to about a pixel) "
        "but the Gaussians then render too fat at the pose stage's smaller render sizes and poses get worse (see README)")
    rounds: int = cfg_field(2, "maximum rounds of plane detection + planar optimisation")
    photo_weight: float = cfg_field(1.0, "lambda_photo: weight of the photometric + silhouette loss")
    normal_weight: float = cfg_field(0.02, "lambda_norm: weight of the depth-normal vs Gaussian-normal loss")
    coplanarity_weight: float = cfg_field(1.0, "lambda_plane: weight of the coplanarity regularisation (0 disables it; "
                                                    "strong enough to move hull-placed faces onto their planes)")
    plane_normal_weight: float = cfg_field(1.0, "weight of the normal-alignment part inside L_plane")
    footprint_alignment: bool = cfg_field(
        False, "L_plane's normal alignment weighs each Gaussian by its opacity x area (its share of the rendered "
               "surface) instead of uniformly, so the few large opaque discs that render a face follow its plane: "
               "median depth error 0.72 -> 0.67 of vanilla's, but poses 87.5 -> 84.2 % (ablation) and 83.3 -> "
               "79.2 % (held-out; see the README)")
    flatten_weight: float = cfg_field(0.1, "weight of the flatness term mean(min scale)/diameter")
    flatten_scale: float = cfg_field(1e-3, "shortest-axis scale after flattening, as a fraction of the diameter")
    assign_distance: float = cfg_field(0.06, "Gaussians within this fraction of the diameter of a plane are assigned to it")
    assign_angle_deg: float = cfg_field(30.0, "max angle between a Gaussian's normal and its plane's normal at assignment")
    fuse_views: int = cfg_field(24, "reference views (farthest-point keyframes) rendered for plane detection")
    fuse_voxel: float = cfg_field(0.005, "voxel size of the fused cloud, as a fraction of the diameter")
    planes: PlaneDetectionConfig = cfg_field(FACE_PLANE_DETECTION, "plane detection (RANSAC on local neighbourhoods; "
                                             "looser than PlaneDetectionConfig's own defaults, see FACE_PLANE_DETECTION)")
    converge_angle_deg: float = cfg_field(2.0, "planes have stopped changing when their mean normal change is below this")
    planar_boundary_band: int = cfg_field(
        1, "planar rounds: pixels left out on each side of every mask's boundary in the photometric and silhouette "
           "terms (0: none); the faces are then placed by the pixels surely inside or outside, not by the soft "
           "edge (box depth error 1.36 -> 0.91 % of the diameter, see the README's reconstruction notes)")

    def view_size(self) -> int:
        """Longer image side of the views ``fit`` needs: the larger of the two training resolutions."""
        return max(self.train_size, self.planar_train_size)


def footprints(model: GaussianModel) -> torch.Tensor:
    """(N,) opacity x area of each Gaussian (the product of its two longest scales): its share of a
    rendered surface when flattened."""
    sc = model.scales.sort(dim=1).values
    return model.opacities.reshape(-1) * sc[:, 1] * sc[:, 2]


def fused_cloud(model: GaussianModel, views: Sequence[TrainView], cfg: PGSConfig, diameter: float):
    """The cloud planes are detected on: planar depth of the keyframe views, fused."""
    poses = np.stack([v.T_cam_obj.numpy() for v in views])
    idx = fps_views(poses, min(cfg.fuse_views, len(views)))
    return render_cloud(model, [views[i] for i in idx], voxel=cfg.fuse_voxel * diameter, backend=cfg.backend)


def assign_planes(model: GaussianModel, planes: PlaneSet, cfg: PGSConfig, diameter: float) -> np.ndarray:
    """(N,) plane label per Gaussian (-1: none)."""
    return planes.assign(model.means.detach().numpy(), cfg.assign_distance * diameter,
                         normals=model.normals().detach().numpy(), max_angle_deg=cfg.assign_angle_deg)


@register("representation", "pgs", config=PGSConfig)
class PlanarGS:
    """Planar GS: vanilla G(0), then plane detection and planar optimisation rounds."""

    def __init__(self, cfg: PGSConfig):
        self.cfg = cfg

    def _extra(self, labels: torch.Tensor, planes: PlaneSet, diameter: float):
        cfg = self.cfg
        pn = torch.from_numpy(planes.normals.astype(np.float32))
        pc = torch.from_numpy(planes.centroids.astype(np.float32))

        def extra(model: GaussianModel, out: dict[str, torch.Tensor], view: TrainView):
            l_norm = normal_consistency_loss(out["plane_depth"], out["normal"], out["alpha"], view.mask, view.K)
            l_flat = model.scales.min(dim=1).values.mean() / diameter
            loss = cfg.normal_weight * l_norm + cfg.flatten_weight * l_flat
            logs = {"norm": float(l_norm.detach()), "flat": float(l_flat.detach())}
            if cfg.coplanarity_weight > 0 and len(planes) > 0:
                wts = footprints(model) if cfg.footprint_alignment else None
                l_plane = coplanarity_loss(model.means, model.normals(), labels, pn, pc, diameter, cfg.plane_normal_weight,
                                           align_weights=wts)
                loss = loss + cfg.coplanarity_weight * l_plane
                logs["plane"] = float(l_plane.detach())
            return loss, logs

        return extra

    def fit(
        self,
        views: Sequence[TrainView],
        box3d: np.ndarray,
        diameter: float,
        seed: int = 0,
        progress: Progress | None = None,
        checkpoints: Checkpointer | None = None,
    ) -> FitResult:
        """Train PGS on ``views`` (see the module docstring); arguments as :meth:`VanillaGS.fit`.

        ``G(0)`` trains on the views resized to ``train_size``, plane detection and the planar
        rounds on them resized to ``planar_train_size`` (when set; views are never enlarged for
        it, so it is capped at the size of the views given).
        """
        cfg = self.cfg
        ck = checkpoints or NoCheckpoints()
        stats: dict = {"rounds": []}
        given = max(views[0].height, views[0].width)
        planar_size = min(cfg.planar_train_size or cfg.train_size, given)
        base_views = resize_views(views, cfg.train_size)
        views = resize_views(views, planar_size)
        stats["planar_train_size"] = planar_size
        model = init_gaussians(cfg, base_views, box3d, seed)
        model, _ = train_stage("vanilla", model, base_views, diameter, cfg.iterations, cfg, seed, ck, progress)
        planes: PlaneSet | None = None
        for r in range(cfg.rounds):
            t0 = time.perf_counter()
            cloud = fused_cloud(model, views, cfg, diameter)
            new_planes = detect_planes(cloud.points, cloud.normals, cfg.planes, diameter)
            change = plane_change(planes, new_planes, cfg.assign_distance * diameter) if planes is not None else None
            planes = new_planes
            labels = assign_planes(model, planes, cfg, diameter)
            if r == 0:
                model.flatten_(cfg.flatten_scale * diameter)
                lab = torch.from_numpy(labels)
                sel = lab >= 0
                if bool(sel.any()):
                    target = torch.from_numpy(planes.normals[labels.clip(0)].astype(np.float32))
                    model.align_normals_(target, sel)
            round_stats = {
                "round": r, "planes": len(planes), "cloud_points": len(cloud),
                "assigned": float((labels >= 0).mean()) if len(labels) else 0.0,
                "detect_s": time.perf_counter() - t0,
            }
            if change is not None:
                round_stats["plane_change_deg"] = change.mean_angle_deg
                if change.converged(cfg.converge_angle_deg):
                    stats["rounds"].append(round_stats | {"converged": True})
                    break
            model, hist = train_stage(
                f"planar-{r}", model, views, diameter, cfg.planar_iterations, cfg, seed + 1 + r, ck, progress,
                densify=False, extra=self._extra(torch.from_numpy(labels), planes, diameter), photo_weight=cfg.photo_weight,
                boundary_band=cfg.planar_boundary_band,
            )
            round_stats.update({k: hist[-1][k] for k in ("photo", "norm", "plane") if hist and k in hist[-1]})
            stats["rounds"].append(round_stats)
        stats["gaussians"] = model.num
        stats["planes"] = len(planes) if planes is not None else 0
        return FitResult(model, planes, stats)


__all__ = ["PGSConfig", "PlanarGS"]
