"""Synthetic camera intrinsics, camera paths around the object, and box-centred crops.

Cameras follow OpenCV (x right, y down, z forward); poses are ``T_cam_obj``. Reference cameras
spiral up over the upper hemisphere; test cameras follow a different, wavier path at another
distance and azimuth phase, so test views are not copies of reference views.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pgpose.types import Camera


def full_camera(rng: np.random.Generator, width: int = 960, height: int = 720) -> Camera:
    """A realistic full-frame camera: fx ~ fy in [800, 1000], principal point slightly off-centre."""
    f = rng.uniform(800, 1000) * width / 960
    K = np.array([
        [f * rng.uniform(0.995, 1.005), 0.0, width / 2 + rng.uniform(-0.03, 0.03) * width],
        [0.0, f, height / 2 + rng.uniform(-0.03, 0.03) * height],
        [0.0, 0.0, 1.0],
    ])
    return Camera(K, width, height)


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """T_cam_obj of a camera at ``eye`` looking at ``target`` with +z (object frame) up.

    Args:
        eye: (3,) camera centre in the object frame.
        target: (3,) point the optical axis goes through.
        roll: rotation about the optical axis, radians.

    Returns:
        (4, 4) object-to-camera transform.
    """
    z = target - eye
    z = z / np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:  # looking straight down: any horizontal x will do
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z])
    T[:3, 3] = -T[:3, :3] @ eye
    return T


@dataclass(frozen=True)
class PathParams:
    """Parameters of one camera path (drawn once per sequence).

    Attributes:
        elev: (lo, hi) elevation range, degrees.
        turns: number of azimuth turns over the sequence (sign = direction).
        phase: starting azimuth, radians.
        wave: elevation oscillations per sequence (0 = monotone spiral from lo to hi).
        distance: mean camera distance, metres.
        jitter: look-at jitter as a fraction of the diameter; roll jitter in radians is half of it.
    """

    elev: tuple[float, float]
    turns: float
    phase: float
    wave: float
    distance: float
    jitter: float


def path_params(rng: np.random.Generator, reference: bool, distance: float) -> PathParams:
    """Path parameters of a reference (spiral, 15-70 deg) or test (wavy, 20-60 deg) sequence."""
    if reference:
        return PathParams((15.0, 70.0), 2.0, rng.uniform(0, 2 * np.pi), 0.0, distance, 0.04)
    return PathParams(
        (rng.uniform(20, 30), rng.uniform(50, 60)), -rng.uniform(0.8, 1.3), rng.uniform(0, 2 * np.pi),
        rng.uniform(1.0, 2.0), distance * rng.uniform(0.85, 1.15), 0.1,
    )


def path_pose(p: PathParams, t: float, diameter: float, rng: np.random.Generator) -> np.ndarray:
    """The camera pose at time ``t`` in [0, 1] along a path, with per-frame jitter.

    Returns:
        (4, 4) T_cam_obj.
    """
    lo, hi = np.radians(p.elev)
    if p.wave == 0.0:
        el = lo + (hi - lo) * t
    else:
        el = (lo + hi) / 2 + (hi - lo) / 2 * np.sin(2 * np.pi * p.wave * t + p.phase)
    az = p.phase + 2 * np.pi * p.turns * t
    dist = p.distance * (1 + 0.08 * np.sin(6 * np.pi * t + p.phase)) * rng.uniform(0.97, 1.03)
    eye = dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    target = rng.normal(0, p.jitter * diameter / 2, 3)
    return look_at(eye, target, roll=rng.normal(0, p.jitter / 2))


def project(K: np.ndarray, T_cam_obj: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Project object-frame points (pixel-edge convention: pixel i covers [i, i+1)).

    Shape:
        points (N, 3) -> (N, 2).
    """
    pc = points @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    uv = pc @ K.T
    return uv[:, :2] / uv[:, 2:3]


@dataclass(frozen=True)
class Crop:
    """A square crop of the full frame resized to ``size`` pixels.

    Attributes:
        x0: left edge of the crop in full-frame pixels.
        y0: top edge of the crop in full-frame pixels.
        side: side length in full-frame pixels.
        size: output side length in pixels.
    """

    x0: float
    y0: float
    side: float
    size: int

    @property
    def scale(self) -> float:
        """Output pixels per full-frame pixel."""
        return self.size / self.side

    def camera(self, full: Camera) -> Camera:
        """The crop's camera: ``full.cropped(x0, y0, side, side).scaled(size / side)``."""
        side = int(np.ceil(self.side))
        cam = full.cropped(self.x0, self.y0, side, side).scaled(self.scale)
        return Camera(cam.K, self.size, self.size)

    def to_crop(self, uv: np.ndarray) -> np.ndarray:
        """Full-frame pixel coordinates to crop pixel coordinates. Shape: (N, 2) -> (N, 2)."""
        return (np.asarray(uv) - [self.x0, self.y0]) * self.scale


def box_crop(box_uv: np.ndarray, size: int, rng: np.random.Generator, margin: float = 1.2) -> Crop:
    """A square crop around projected box corners, with a little random shift and zoom.

    Args:
        box_uv: (8, 2) projected box corners in full-frame pixels.
        size: output size in pixels.
        rng: random generator.
        margin: side length as a multiple of the larger box extent.
    """
    lo, hi = box_uv.min(0), box_uv.max(0)
    side = float(max(hi - lo) * margin * rng.uniform(0.97, 1.05))
    centre = (lo + hi) / 2 + rng.uniform(-0.03, 0.03, 2) * side
    return Crop(float(centre[0] - side / 2), float(centre[1] - side / 2), side, size)
