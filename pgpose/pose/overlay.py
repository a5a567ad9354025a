"""Drawing a pose on an image: the projected 3D box and the object's axes."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pgpose.errors import ShapeError

#: Corner pairs of a box whose corners are ordered by (x, y, z) sign bits, as ``box3d_corners.txt``.
_EDGES = [(0, 1), (0, 2), (1, 3), (2, 3), (4, 5), (4, 6), (5, 7), (6, 7), (0, 4), (1, 5), (2, 6), (3, 7)]


def project(points: np.ndarray, K: np.ndarray, T_cam_obj: np.ndarray) -> np.ndarray:
    """Continuous pixel coordinates of object-frame points.

    Shape:
        points (N, 3), K (3, 3), T_cam_obj (4, 4) -> (N, 2)
    """
    p = np.asarray(points, np.float64) @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    uv = p @ np.asarray(K, np.float64).T
    return uv[:, :2] / np.clip(uv[:, 2:3], 1e-9, None)


def box_edges(corners: np.ndarray) -> list[tuple[int, int]]:
    """The 12 edges of an axis-aligned box given its 8 corners in any order.

    Two corners share an edge when they differ in exactly one coordinate.

    Shape:
        corners (8, 3)
    """
    c = np.asarray(corners, np.float64)
    if c.shape != (8, 3):
        raise ShapeError(f"box_edges: expected (8, 3) corners, got {c.shape}")
    lo, hi = c.min(0), c.max(0)
    bits = (np.abs(c - hi) < np.abs(c - lo)).astype(int)
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8) if np.abs(bits[i] - bits[j]).sum() == 1]
    return edges if len(edges) == 12 else _EDGES


def draw_pose(image: np.ndarray, K: np.ndarray, T_cam_obj: np.ndarray, box3d: np.ndarray,
              axis_length: float | None = None, color: tuple[int, int, int] = (0, 255, 0), thickness: int = 2) -> np.ndarray:
    """A copy of ``image`` with the projected box and the object's x/y/z axes (red/green/blue).

    Args:
        image: (H, W, 3) uint8 RGB.
        K: (3, 3) intrinsics of ``image``.
        T_cam_obj: (4, 4) pose.
        box3d: (8, 3) box corners in the object frame.
        axis_length: axis length in metres (default: half the box's largest extent).
        color: RGB colour of the box.
        thickness: line width in pixels.

    Returns:
        (H, W, 3) uint8 RGB.
    """
    out = np.ascontiguousarray(image.copy())
    box3d = np.asarray(box3d, np.float64)
    shift = 4  # sub-pixel drawing: coordinates in 1/16 px; OpenCV's pixel centres are integers
    def pt(p: np.ndarray) -> tuple[int, int]:
        return int(round((p[0] - 0.5) * 16)), int(round((p[1] - 0.5) * 16))

    uv = project(box3d, K, T_cam_obj)
    for i, j in box_edges(box3d):
        cv2.line(out, pt(uv[i]), pt(uv[j]), color, thickness, cv2.LINE_AA, shift)
    center = box3d.mean(0)
    length = axis_length or 0.5 * float((box3d.max(0) - box3d.min(0)).max())
    axes = project(np.vstack([center, center + np.eye(3) * length]), K, T_cam_obj)
    for k, col in enumerate(((255, 0, 0), (0, 255, 0), (0, 0, 255))):
        cv2.line(out, pt(axes[0]), pt(axes[k + 1]), col, thickness, cv2.LINE_AA, shift)
    return out


def put_label(image: np.ndarray, text: str, scale: float = 0.6, color: tuple[int, int, int] = (255, 255, 0),
              thickness: int = 2, margin: int = 6) -> np.ndarray:
    """Draw ``text`` at the image's top left (in place), wrapped at word boundaries to the
    image's width and, where the lines are still too wide or too many for the image, in a
    smaller font (down to a third of ``scale``), each line on a dark band so it reads over any
    background.

    Args:
        image: (H, W, 3) uint8 image, drawn into.
        text: the label.
        scale: OpenCV font scale at which the label is drawn where it fits.
        color: RGB text colour.
        thickness: stroke width in pixels.
        margin: pixels left free at the image's left and right edges.

    Returns:
        ``image``.
    """
    font = cv2.FONT_HERSHEY_SIMPLEX
    width = max(image.shape[1] - 2 * margin, 1)
    words = text.split()
    if not words:
        return image

    def wide(s: str, sc: float) -> int:
        return cv2.getTextSize(s, font, sc, thickness)[0][0]

    def layout(sc: float) -> list[str]:
        lines: list[str] = []
        for w in words:
            if lines and wide(f"{lines[-1]} {w}", sc) <= width:
                lines[-1] = f"{lines[-1]} {w}"
            else:
                lines.append(w)
        return lines

    def fits(sc: float, lines: list[str]) -> bool:
        (_, h), base = cv2.getTextSize("Ag", font, sc, thickness)
        return max(wide(w, sc) for w in lines) <= width and margin + len(lines) * (h + base + 4) <= image.shape[0]

    for k in range(9):  # the largest of nine scales from `scale` down to a third of it at which the label fits
        sc = scale * (1 - k / 12)
        lines = layout(sc)
        if fits(sc, lines):
            break
    scale = sc
    (_, h), base = cv2.getTextSize("Ag", font, scale, thickness)
    y = margin
    for line in lines:
        if y + h + base > image.shape[0]:
            break
        cv2.rectangle(image, (margin - 2, y), (min(margin + wide(line, scale) + 2, image.shape[1] - 1), y + h + base + 2),
                      (0, 0, 0), -1)
        cv2.putText(image, line, (margin, y + h + 1), font, scale, color, thickness, cv2.LINE_AA)
        y += h + base + 4
    return image


def write_overlay(path: str | Path, image: np.ndarray, K: np.ndarray, T_cam_obj: np.ndarray | None,
                  box3d: np.ndarray, label: str = "") -> Path:
    """Write the overlay PNG of a pose (the plain image with ``label`` when there is no pose)."""
    out = image if T_cam_obj is None else draw_pose(image, K, T_cam_obj, box3d)
    out = np.ascontiguousarray(out.copy())
    if label:
        put_label(out, label)
    from pgpose.viz import write_png

    return write_png(Path(path), out)
