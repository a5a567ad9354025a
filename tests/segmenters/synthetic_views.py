"""Helpers of the segmenter tests: a coloured box rendered over a textured background."""

from __future__ import annotations

import cv2
import numpy as np

H, W = 120, 160
K = np.array([[190.0, 0.0, 83.3], [0.0, 195.0, 57.6], [0.0, 0.0, 1.0]])
HALF = np.array([0.05, 0.04, 0.03])  # object half extents, metres
FACE_COLOURS = [(220, 40, 40), (200, 60, 30), (230, 200, 30), (210, 180, 50), (40, 190, 60), (60, 170, 40)]


def box_corners(half: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    return signs * half


def look_at(centre: np.ndarray) -> np.ndarray:
    """T_cam_obj of a camera at ``centre`` (object frame) looking at the origin, OpenCV axes."""
    z = -centre / np.linalg.norm(centre)
    x = np.cross(np.array([0.0, 0.0, -1.0]), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ centre
    return T


def project(pts: np.ndarray, T: np.ndarray) -> np.ndarray:
    cam = pts @ T[:3, :3].T + T[:3, 3]
    return (cam[:, :2] / cam[:, 2:]) @ K[:2, :2].T + K[:2, 2]


def fill(img: np.ndarray, uv: np.ndarray, colour) -> None:
    pts = np.round((uv - 0.5) * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillConvexPoly(img, cv2.convexHull(pts), colour, lineType=cv2.LINE_8, shift=4)


def render(T: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(image, true mask) of the box seen from pose ``T`` over a blue-grey texture."""
    noise = cv2.GaussianBlur(rng.random((H, W)).astype(np.float32), (0, 0), 1.5)
    noise = (noise - noise.min()) / (np.ptp(noise) + 1e-9)
    img = np.stack([60 + 50 * noise, 80 + 60 * noise, 120 + 80 * noise], axis=-1).astype(np.uint8)
    corners = box_corners(HALF)
    cam_centre = -T[:3, :3].T @ T[:3, 3]
    for axis in range(3):
        for side, sign in enumerate((-1, 1)):
            normal = np.zeros(3)
            normal[axis] = sign
            if np.dot(cam_centre - sign * HALF[axis] * normal, normal) <= 0:
                continue  # back face
            face = corners[corners[:, axis] * sign > 0]
            fill(img, project(face, T), FACE_COLOURS[2 * axis + side])
    mask = np.zeros((H, W), np.uint8)
    fill(mask, project(corners, T), 1)
    return img, mask.astype(bool)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool masks."""
    return float((a & b).sum() / max((a | b).sum(), 1))
