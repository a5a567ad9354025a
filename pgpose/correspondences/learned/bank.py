"""A bank of renders of the object's Gaussians: the raw material of the training crops.

Each bank entry is one random pose rendered at the network resolution: the record's colour
(the reference appearance), the alpha mask, object coordinates (the rendered planar
depth back-projected along each pixel's ray through K and T, so a pixel and its 3D target lie on one
ray), and the camera-frame normal map of the planar representation (used to relight the entry). Poses are drawn around the reference
cameras' viewing directions and distances, with random in-plane rotation, and the crop is cut
around the projected object box the way a query crop is cut around a detected object: centred
within a jitter, the object filling 50-90% of the side, sometimes cut by the border; a fraction
of the entries are zoomed out (small object) so that the network also fires on small objects
when it localises the object in a full camera frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import torch

from pgpose.errors import ShapeError
from pgpose.render import rasterize
from pgpose.representations.gaussians import GaussianModel


@dataclass
class RenderBank:
    """Pre-rendered training views at ``size x size``.

    Attributes:
        rgb: (N, H, W, 3) uint8 record colour.
        alpha: (N, H, W) uint8 accumulated opacity times 255.
        coords: (N, H, W, 3) float16 object coordinates normalised by the box
            (``(X - centre) / (extent / 2)``, so the box spans [-1, 1]); 0 where alpha is ~0.
            They may leave [-1, 1] slightly where Gaussians extend beyond the box.
        normals: (N, H, W, 3) float16 unit camera-frame normals (0 where alpha is ~0).
        K: (N, 3, 3) float32 intrinsics of each render (continuous pixel convention).
        T: (N, 4, 4) float32 object-to-camera poses.
    """

    rgb: np.ndarray
    alpha: np.ndarray
    coords: np.ndarray
    normals: np.ndarray
    K: np.ndarray
    T: np.ndarray

    def __len__(self) -> int:
        return int(self.rgb.shape[0])


@lru_cache(maxsize=4)
def raster_pixel_center(backend: str = "cpu") -> float:
    """Image coordinate of the centre of pixel 0 as the rasterizer renders it (0 or 0.5).

    Measured once by rendering a tiny Gaussian on a pixel corner/centre, so the bank follows the
    rasterizer whichever convention it uses; bank intrinsics are then expressed in the project's
    continuous convention (pixel ``(i, j)`` centred at ``(j + 0.5, i + 0.5)``).
    """
    K = torch.tensor([[50.0, 0.0, 8.0], [0.0, 50.0, 8.0], [0.0, 0.0, 1.0]])
    out = rasterize(torch.tensor([[0.0, 0.0, 1.0]]), torch.tensor([[1.0, 0.0, 0.0, 0.0]]), torch.full((1, 3), 0.004),
                    torch.tensor([0.9]), torch.ones(1, 3), K, torch.eye(4), 16, 16, backend=backend)
    a = out["alpha"].detach().double().numpy()
    u = float((a.sum(0) * np.arange(16)).sum() / a.sum())  # centroid column index of u = 8
    return round(2 * (8.0 - u)) / 2


def look_at_pose(direction: np.ndarray, distance: float, target: np.ndarray, roll: float, up: np.ndarray) -> np.ndarray:
    """T_cam_obj of a camera at ``target + distance * direction`` looking at ``target``.

    Args:
        direction: (3,) unit vector from the target towards the camera, object frame.
        distance: camera distance in metres.
        target: (3,) point on the optical axis.
        roll: rotation about the optical axis, radians.
        up: (3,) object-frame direction that appears upwards before the roll.

    Returns:
        (4, 4) object-to-camera transform.
    """
    z = -np.asarray(direction, np.float64)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll), math.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z])
    T[:3, 3] = -T[:3, :3] @ (np.asarray(target) + distance * np.asarray(direction))
    return T


def _perturb_direction(d: np.ndarray, max_angle: float, rng: np.random.Generator) -> np.ndarray:
    """A direction uniformly drawn on the spherical cap of half-angle ``max_angle`` around ``d``."""
    cos_t = 1 - rng.random() * (1 - math.cos(max_angle))
    sin_t = math.sqrt(max(0.0, 1 - cos_t**2))
    a = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    phi = rng.uniform(0, 2 * math.pi)
    v = cos_t * d + sin_t * (math.cos(phi) * a + math.sin(phi) * b)
    return v / np.linalg.norm(v)


def sample_views(ref_poses: np.ndarray, box3d: np.ndarray, n: int, size: int, rng: np.random.Generator, *,
                 cone_deg: float = 25.0, roll_deg: float = 45.0, small_fraction: float = 0.15,
                 focal: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """Random poses around the reference views and square crop intrinsics around the object.

    Args:
        ref_poses: (V, 4, 4) reference ``T_cam_obj``.
        box3d: (8, 3) object box corners.
        n: number of views.
        size: crop side in pixels.
        rng: random generator.
        cone_deg: viewing directions are drawn within this angle of a random reference direction.
        roll_deg: in-plane rotation drawn uniformly in ``[-roll_deg, roll_deg]`` on top of the
            reference camera's roll.
        small_fraction: fraction of zoomed-out views (object filling 12-45% of the side).
        focal: focal length of the full camera before cropping (only the perspective depends on
            it, through the distance).

    Returns:
        ``(K (n, 3, 3), T (n, 4, 4))`` in the continuous pixel convention.
    """
    ref_poses = np.asarray(ref_poses, np.float64)
    if ref_poses.ndim != 3 or ref_poses.shape[1:] != (4, 4) or len(ref_poses) == 0:
        raise ShapeError(f"sample_views: expected reference poses of shape (V, 4, 4), got {ref_poses.shape}")
    box = np.asarray(box3d, np.float64)
    centre = (box.min(0) + box.max(0)) / 2
    diag = float(np.linalg.norm(box.max(0) - box.min(0)))
    cams = np.einsum("vji,vj->vi", ref_poses[:, :3, :3], -ref_poses[:, :3, 3])  # camera centres, object frame
    dists = np.linalg.norm(cams - centre, axis=1)
    Ks, Ts = np.zeros((n, 3, 3)), np.zeros((n, 4, 4))
    for k in range(n):
        r = int(rng.integers(len(ref_poses)))
        d = _perturb_direction((cams[r] - centre) / dists[r], math.radians(cone_deg), rng)
        dist = rng.uniform(dists.min() * 0.9, dists.max() * 1.1)
        up = -ref_poses[r, 1, :3]  # the reference camera's up direction in the object frame
        target = centre + rng.normal(0, 0.03 * diag, 3)
        T = look_at_pose(d, dist, target, math.radians(rng.uniform(-roll_deg, roll_deg)), up)
        pc = box @ T[:3, :3].T + T[:3, 3]
        uv = focal * pc[:, :2] / pc[:, 2:3]
        lo, hi = uv.min(0), uv.max(0)
        fill = rng.uniform(0.12, 0.45) if rng.random() < small_fraction else rng.uniform(0.5, 0.9)
        side = float(max(hi - lo)) / fill
        shift = rng.uniform(-0.08, 0.08, 2) if rng.random() > 0.1 else rng.uniform(-0.3, 0.3, 2)
        c = (lo + hi) / 2 + shift * side
        s = size / side
        Ks[k] = [[focal * s, 0, (size / 2) - c[0] * s], [0, focal * s, (size / 2) - c[1] * s], [0, 0, 1]]
        Ts[k] = T
    return Ks, Ts


def render_bank(gaussians: GaussianModel, box3d: np.ndarray, K: np.ndarray, T: np.ndarray, size: int, *,
                backend: str = "cpu", progress=None) -> RenderBank:
    """Render the Gaussians from every view.

    Args:
        gaussians: the record's Gaussians (object frame).
        box3d: (8, 3) object box corners (for the coordinate normalisation).
        K: (N, 3, 3) intrinsics (continuous pixel convention).
        T: (N, 4, 4) object-to-camera poses.
        size: render side in pixels.
        backend: rasterizer backend.
        progress: optional ``(step, total)`` callback.

    Returns:
        The bank (see :class:`RenderBank`).
    """
    box = np.asarray(box3d, np.float64)
    centre, half = (box.min(0) + box.max(0)) / 2, np.maximum(box.max(0) - box.min(0), 1e-6) / 2
    shift = raster_pixel_center(backend) - 0.5
    g = gaussians.detach()
    means, quats, scales, opac, sh = g.means, g.unit_quats, g.scales, g.opacities, g.sh
    n = len(K)
    rgb = np.zeros((n, size, size, 3), np.uint8)
    alpha = np.zeros((n, size, size), np.uint8)
    coords = np.zeros((n, size, size, 3), np.float16)
    normals = np.zeros((n, size, size, 3), np.float16)
    jj, ii = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    pix = np.stack([jj, ii, np.ones_like(jj)], -1)  # continuous pixel centres
    with torch.no_grad():
        for k in range(n):
            Kr = torch.tensor(K[k], dtype=torch.float32)
            Kr[0, 2] += shift
            Kr[1, 2] += shift
            out = rasterize(means, quats, scales, opac, sh, Kr, torch.tensor(T[k], dtype=torch.float32), size, size,
                            backend=backend)
            a = out["alpha"].numpy()
            depth = out["plane_depth"].numpy()  # ray-plane intersection (the mean depth is off-surface)
            depth = np.where(depth > 0, depth, out["depth"].numpy())
            valid = (a > 1e-3) & (depth > 0)
            # object coordinates: back-project the planar depth along each pixel's ray
            cam = (pix @ np.linalg.inv(K[k]).T) * depth[..., None]
            obj = (cam - T[k][:3, 3]) @ T[k][:3, :3]
            rgb[k] = (out["rgb"].clamp(0, 1) * 255 + 0.5).to(torch.uint8).numpy()
            alpha[k] = (np.clip(a, 0, 1) * 255 + 0.5).astype(np.uint8)
            coords[k] = np.where(valid[..., None], (obj - centre) / half, 0.0)
            nrm = out["normal"].numpy()
            normals[k] = np.where(valid[..., None], nrm / np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-6), 0.0)
            if progress is not None:
                progress(k + 1, n)
    return RenderBank(rgb, alpha, coords, normals, np.asarray(K, np.float32), np.asarray(T, np.float32))


def reference_crop_views(K: np.ndarray, T: np.ndarray, box3d: np.ndarray, n: int, size: int,
                         rng: np.random.Generator, *, roll_deg: float = 15.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Jittered crops of one reference frame, as exact pinhole views of the same camera.

    A crop with an in-plane rotation, a scale and an offset is the image of the reference
    camera rolled about its optical axis with new intrinsics, so it is related to the frame by
    the homography ``H = K' R K^-1`` (exact for every depth): the targets rendered at
    ``(K', R T)`` line up with the warped frame pixel for pixel. The object fills 50-90 % of the
    crop side, centred within the same jitter as :func:`sample_views`.

    Args:
        K: (3, 3) intrinsics of the reference frame (continuous pixel convention).
        T: (4, 4) its ``T_cam_obj``.
        box3d: (8, 3) object box corners.
        n: crops to draw.
        size: crop side in pixels.
        rng: random generator.
        roll_deg: in-plane rotation drawn uniformly in ``[-roll_deg, roll_deg]``.

    Returns:
        ``(H (n, 3, 3), K' (n, 3, 3), T' (n, 4, 4))``: frame-to-crop homographies (continuous
        convention), the crops' intrinsics (square pixels) and poses.
    """
    K = np.asarray(K, np.float64)
    T = np.asarray(T, np.float64)
    pc = np.asarray(box3d, np.float64) @ T[:3, :3].T + T[:3, 3]
    f = 0.5 * (K[0, 0] + K[1, 1])
    Hs, Ks, Ts = np.zeros((n, 3, 3)), np.zeros((n, 3, 3)), np.zeros((n, 4, 4))
    for k in range(n):
        a = math.radians(rng.uniform(-roll_deg, roll_deg))
        R = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
        rc = pc @ R.T
        uv = f * rc[:, :2] / rc[:, 2:3]  # rolled camera, unit principal point offset, focal f
        lo, hi = uv.min(0), uv.max(0)
        side = float(max(hi - lo)) / rng.uniform(0.5, 0.9)
        shift = rng.uniform(-0.08, 0.08, 2) if rng.random() > 0.1 else rng.uniform(-0.3, 0.3, 2)
        c = (lo + hi) / 2 + shift * side
        s = size / side
        Kn = np.array([[f * s, 0, size / 2 - c[0] * s], [0, f * s, size / 2 - c[1] * s], [0, 0, 1]])
        Tn = T.copy()
        Tn[:3, :3] = R @ T[:3, :3]
        Tn[:3, 3] = R @ T[:3, 3]
        Hs[k], Ks[k], Ts[k] = Kn @ R @ np.linalg.inv(K), Kn, Tn
    return Hs, Ks, Ts


def reference_bank(gaussians: GaussianModel, box3d: np.ndarray, images: list[np.ndarray], masks: list[np.ndarray],
                   K: np.ndarray, T: np.ndarray, per_frame: int, size: int, rng: np.random.Generator, *,
                   roll_deg: float = 15.0, backend: str = "cpu", progress=None) -> RenderBank:
    """Bank entries cut from the real reference frames, with targets rendered from the Gaussians.

    Renders carry the record's baked, slightly blurred appearance; the reference frames carry the
    object's real shading, edges and fine texture. Each frame gives ``per_frame`` jittered crops
    (:func:`reference_crop_views`); the entry's colour is the warped frame, its alpha the warped
    reference mask times the rendered alpha (so no target lies where the Gaussians see nothing),
    its coordinates and normals those rendered at the crop's pose.

    Args:
        gaussians: the record's Gaussians.
        box3d: (8, 3) object box corners.
        images: V reference frames, (H, W, 3) uint8 RGB.
        masks: V reference masks, (H, W) bool.
        K: (V, 3, 3) their intrinsics.
        T: (V, 4, 4) their poses.
        per_frame: crops per frame.
        size: crop side in pixels.
        rng: random generator.
        roll_deg: in-plane rotation range of the crops.
        backend: rasterizer backend.
        progress: optional ``(step, total)`` callback.

    Returns:
        A :class:`RenderBank` of ``V * per_frame`` entries.

    Raises:
        ShapeError: lists of different lengths, or a mask that does not match its image.
    """
    if not (len(images) == len(masks) == len(K) == len(T)):
        raise ShapeError(f"reference_bank: {len(images)} images, {len(masks)} masks, {len(K)} K and {len(T)} poses")
    images = [np.asarray(img) for img in images]
    masks = [np.asarray(m, np.float32) for m in masks]
    for v, (img, m) in enumerate(zip(images, masks, strict=True)):
        if m.shape != img.shape[:2]:
            raise ShapeError(f"reference_bank: mask {v} of shape {m.shape} does not match its image {img.shape[:2]}")
    views = [reference_crop_views(K[v], T[v], box3d, per_frame, size, rng, roll_deg=roll_deg) for v in range(len(images))]
    Hs, Ks, Ts = (np.concatenate([np.zeros((0, *shape))] + [v[i] for v in views])
                  for i, shape in enumerate(((3, 3), (3, 3), (4, 4))))
    bank = render_bank(gaussians, box3d, Ks, Ts, size, backend=backend, progress=progress)
    half = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])  # OpenCV pixel -> continuous
    for k in range(len(Hs)):
        v = k // per_frame
        img, m = images[v], masks[v]
        Hcv = np.linalg.inv(half) @ Hs[k] @ half
        scale = Ks[k][0, 0] / (0.5 * (K[v][0, 0] + K[v][1, 1]))
        if scale < 0.9:  # pre-filter against aliasing when the crop shrinks the frame
            img = cv2.GaussianBlur(img, (0, 0), 0.5 * math.sqrt(1.0 / scale**2 - 1.0))
        bank.rgb[k] = cv2.warpPerspective(img, Hcv, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        mw = cv2.warpPerspective(m, Hcv, (size, size), flags=cv2.INTER_LINEAR)
        bank.alpha[k] = (np.minimum(mw, bank.alpha[k] / 255.0) * 255 + 0.5).astype(np.uint8)
    return bank


def concat_banks(*banks: RenderBank) -> RenderBank:
    """One bank holding the entries of every bank in order."""
    return RenderBank(*(np.concatenate([getattr(b, f) for b in banks]) for f in ("rgb", "alpha", "coords", "normals", "K", "T")))
