"""Template viewpoints: directions spread evenly over the sphere and look-at camera poses."""

from __future__ import annotations

import math

import numpy as np

from pgpose.errors import ConfigError, ShapeError


def fibonacci_sphere(count: int) -> np.ndarray:
    """Unit vectors spread evenly over the sphere (Fibonacci / golden-angle lattice).

    Args:
        count: number of directions, >= 1.

    Returns:
        Unit directions; the z components are equally spaced in (-1, 1).

    Shape:
        -> (count, 3)
    """
    if count < 1:
        raise ConfigError(f"fibonacci_sphere: count must be >= 1, got {count}")
    i = np.arange(count, dtype=np.float64)
    z = 1.0 - (2.0 * i + 1.0) / count
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack((r * np.cos(phi), r * np.sin(phi), z), axis=1)


def hemisphere_directions(count: int, hemisphere: str, up: np.ndarray | None = None) -> np.ndarray:
    """``count`` viewing directions over the whole sphere or over one half of it.

    Args:
        count: number of directions returned.
        hemisphere: ``both`` (whole sphere), ``upper`` (directions with a positive component
            along ``up``) or ``lower`` (negative component).
        up: the axis that splits the sphere (unit or not); required unless ``both``.

    Returns:
        Unit directions from the object centre towards the cameras.

    Shape:
        up (3,) -> (count, 3)

    Raises:
        ConfigError: unknown ``hemisphere`` or a missing/zero ``up``.
    """
    if hemisphere == "both":
        return fibonacci_sphere(count)
    if hemisphere not in ("upper", "lower"):
        raise ConfigError(f"templates.hemisphere: expected 'both', 'upper' or 'lower', got {hemisphere!r}")
    if up is None or not np.linalg.norm(up) > 0:
        raise ConfigError("templates.hemisphere: a half sphere needs a non-zero 'up' direction")
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    dirs = fibonacci_sphere(2 * count)  # z-symmetric lattice: exactly half lies above z = 0
    dirs = dirs[dirs[:, 2] > 0] if hemisphere == "upper" else dirs[dirs[:, 2] < 0]
    return dirs @ rotation_between(np.array([0.0, 0.0, 1.0]), up).T


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``a`` to direction ``b``.

    Shape:
        a (3,), b (3,) -> (3, 3)
    """
    a = np.asarray(a, dtype=np.float64) / np.linalg.norm(a)
    b = np.asarray(b, dtype=np.float64) / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1.0 + 1e-12:  # opposite: half turn about any axis orthogonal to a
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``T_cam_obj`` of an OpenCV camera at ``eye`` looking at ``target`` (object frame).

    The camera's z axis points at the target and its image y axis (down) is as close as
    possible to ``-up``; when the view is (anti)parallel to ``up`` another axis is used, so the
    pose is always defined.

    Shape:
        eye (3,), target (3,), up (3,) -> (4, 4)
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    norm = np.linalg.norm(z)
    if not norm > 0:
        raise ShapeError("look_at: eye and target coincide")
    z /= norm
    for cand in (np.asarray(up, dtype=np.float64), np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])):
        y = -cand - (-cand @ z) * z  # image down = -up, made orthogonal to the view axis
        if np.linalg.norm(y) > 1e-6 * max(np.linalg.norm(cand), 1e-12):
            break
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    R = np.stack((x, y, z))  # rows: camera axes in object coordinates (object -> camera)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ eye
    return T
